"""Threads that share a batch's heavy array work (no global state: a study owns its threads).

numpy releases the GIL inside its large loops (random draws, LAPACK calls over a
whole batch), so a batch's few heavy steps run in parallel when they are split by
samples. Short numpy calls on per-sample vectors do not: two threads taking turns on
one GIL run them slower than one thread, so those stay on the calling thread. Every
split is by whole samples (or random-stream blocks) and each sample is computed alone,
so a result does not depend on the number of threads.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TypeVar

T = TypeVar("T")

#: Fewest samples per thread when a batch's work is split (below it the split costs more than it saves).
MIN_ROWS_PER_THREAD = 128


@dataclass(frozen=True, slots=True)
class Threads:
    """The calling thread and ``count - 1`` helpers of ``pool``."""

    pool: ThreadPoolExecutor
    count: int

    def map(self, fn: Callable[[int, int], T], n: int, minimum: int = MIN_ROWS_PER_THREAD) -> list[T]:
        """``fn(a, b)`` over contiguous ranges covering ``0..n`` of at least ``minimum`` items, one per thread.

        The first range runs on the calling thread (it starts at once), the others on the helpers.
        """
        parts = max(1, min(self.count, n // max(1, minimum)))
        edges = [n * i // parts for i in range(parts + 1)]
        ranges = list(itertools.pairwise(edges))
        helpers = [self.pool.submit(fn, a, b) for a, b in ranges[1:]]
        first = fn(*ranges[0])
        return [first] + [h.result() for h in helpers]


@contextmanager
def study_threads(count: int) -> Iterator[Threads | None]:
    """``count`` threads for one study (``None`` for one): the helpers are started at once."""
    if count <= 1:
        yield None
        return
    with ThreadPoolExecutor(max_workers=count - 1) as pool:
        for _ in range(count - 1):  # a pool starts a thread per task while none is idle
            pool.submit(int)
        yield Threads(pool, count)


def run_split(fn: Callable[[int, int], T], n: int, threads: Threads | None) -> list[T]:
    """``fn(a, b)`` over sample ranges covering ``0..n``: one range, or one per thread of ``threads``."""
    return [fn(0, n)] if threads is None else threads.map(fn, n)
