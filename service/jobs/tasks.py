"""The worker tasks: plain picklable functions the runners execute (no database, no HTTP).

The workers encode a chunk's per-sample arrays for storage and summarise a grid
point from the stored encodings, so the service process only moves bytes between
the runner and the database and never spends its interpreter lock on per-sample
arrays. The encoding (three ``.npy`` records, no pickle) is lossless: a point
summarised from stored chunks is bitwise ``squeal_model.run_study``.
"""

from __future__ import annotations

import io
import json
import math
import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from squeal_model import (
    Analysis,
    ModelParams,
    Sensitivity,
    StudyPoint,
    Sweep,
    analyse,
    sample_range,
    sensitivity,
    summarise,
    sweep,
)
from squeal_model.montecarlo import SampleBatch

__all__ = [
    "NonFiniteResultError",
    "SyncStoppedError",
    "analyse_task",
    "as_json",
    "check_stop_token",
    "decode_batch",
    "encode_batch",
    "sample_chunk",
    "sensitivity_task",
    "summarise_chunk_file",
    "summarise_chunks",
    "sweep_task",
    "write_chunk_file",
]


class SyncStoppedError(Exception):
    """A synchronous task's stop token was deleted (its request was abandoned): the task stopped."""


class NonFiniteResultError(Exception):
    """A synchronous task's result holds NaN or infinity (JSON cannot carry it)."""


def _all_finite(value: Any) -> bool:
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(_all_finite(v) for v in value.values())
    if isinstance(value, list | tuple):
        return all(_all_finite(v) for v in value)
    return True


def as_json(fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> bytes:
    """``fn(*args, **kwargs).to_dict()`` as JSON bytes, made on the worker.

    A sweep of 2001 points is a 1.5 MB answer whose conversion, checks and serialisation took
    about 0.2 s: in the service they stalled the event loop (and every status poll) that long.

    Raises
    ------
    NonFiniteResultError
        The result holds a non-finite number.
    """
    result = fn(*args, **kwargs)
    check_stop_token(kwargs.get("stop_token"), "after it computed")  # the answer would be lost
    d = result.to_dict()
    if not _all_finite(d):
        raise NonFiniteResultError("the model gives non-finite results for these parameters")
    return json.dumps(d, allow_nan=False, separators=(",", ":")).encode()


def check_stop_token(stop_token: str | None, where: str = "before it started") -> None:
    """Raise :class:`SyncStoppedError` when the file ``stop_token`` is gone (its request was abandoned).

    A task that waited in an executor's queue looks before it computes: a process pool hands a
    task or two to its call queue early, where the task can no longer be cancelled.
    """
    if stop_token is not None and not os.path.exists(stop_token):
        raise SyncStoppedError(where)


def analyse_task(params: ModelParams, *, stop_token: str | None = None, **kwargs: Any) -> Analysis:
    """``squeal_model.analyse(params, **kwargs)``, unless its request was abandoned before it started."""
    check_stop_token(stop_token)
    return analyse(params, **kwargs)


def sensitivity_task(params: ModelParams, *, stop_token: str | None = None, **kwargs: Any) -> Sensitivity:
    """``squeal_model.sensitivity(params, **kwargs)``, unless its request was abandoned before it started."""
    check_stop_token(stop_token)
    return sensitivity(params, **kwargs)


def sweep_task(params: ModelParams, mu: np.ndarray, *, stop_token: str | None = None, **kwargs: Any) -> Sweep:
    """``squeal_model.sweep(params, mu, **kwargs)`` that stops when the file ``stop_token`` is gone.

    It looks after each batch of friction coefficients the core computes (``SWEEP_CHUNK``, 2048:
    a fraction of a second at the paper's resolution) and raises :class:`SyncStoppedError`.
    """

    def progress(done: int, total: int) -> None:
        check_stop_token(stop_token, f"after {done} of {total} friction coefficients")

    check_stop_token(stop_token)
    return sweep(params, mu, progress=progress, **kwargs)


def encode_batch(batch: SampleBatch) -> bytes:
    """Per-sample arrays of a batch as bytes (three ``.npy`` records, no pickle)."""
    buf = io.BytesIO()
    for arr in (batch.unstable, batch.frequency_hz, batch.growth_rate_per_s):
        np.save(buf, np.ascontiguousarray(arr), allow_pickle=False)
    return buf.getvalue()


def decode_batch(start: int, stop: int, data: bytes) -> SampleBatch:
    """Inverse of :func:`encode_batch`."""
    buf = io.BytesIO(data)
    unstable, freq, growth = (np.load(buf, allow_pickle=False) for _ in range(3))
    return SampleBatch(start=start, stop=stop, unstable=unstable, frequency_hz=freq, growth_rate_per_s=growth)


def sample_chunk(params: ModelParams, point: StudyPoint, start: int, stop: int, *, tolerance: float) -> bytes:
    """Samples ``start <= i < stop`` of a point (``squeal_model.sample_range``), encoded for storage."""
    return encode_batch(sample_range(params, point, start, stop, tolerance=tolerance))


def summarise_chunks(chunks: Sequence[tuple[int, int, bytes]]) -> dict[str, Any]:
    """The ``squeal study --json`` object of a point from its encoded chunks ``(start, stop, data)``."""
    return summarise([decode_batch(a, b, d) for a, b, d in chunks]).to_dict()


def write_chunk_file(path: str, chunks: Sequence[tuple[int, int, bytes]]) -> list[tuple[int, int, int]]:
    """Write encoded chunks one after the other to ``path``; return their ``(start, stop, size)``.

    For an executor on the same host: handing a point's data (megabytes) over as a file keeps the
    service from pickling it, which holds the interpreter lock for tens of milliseconds at once.
    """
    with open(path, "wb") as f:
        for _, _, data in chunks:
            f.write(data)
    return [(a, b, len(data)) for a, b, data in chunks]


def summarise_chunk_file(path: str, layout: Sequence[tuple[int, int, int]]) -> dict[str, Any]:
    """:func:`summarise_chunks` of the chunks :func:`write_chunk_file` wrote to ``path``."""
    with open(path, "rb") as f:
        return summarise_chunks([(a, b, f.read(size)) for a, b, size in layout])
