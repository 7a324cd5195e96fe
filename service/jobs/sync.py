"""The synchronous endpoints' share of the runner: a concurrency cap, a time limit, cancellation.

``POST /v1/analyses``, ``/v1/sweeps`` and ``/v1/sensitivity`` compute while the client waits, on the
same runner as the studies. :class:`SyncWork` admits at most ``limit`` of them at once (``429``
beyond, with ``Retry-After``), answers ``504`` when one takes longer than ``timeout_s``, and drops
the work of a client that disconnects. A slot is freed only when its task has really stopped (a
task already running in a worker process runs to its end), so the cap always bounds the workers
that synchronous requests hold and studies and ``/readyz`` keep the rest.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from ..errors import ApiError
from .runners import Runner

__all__ = ["SyncWork"]

T = TypeVar("T")


class SyncWork:
    """Run synchronous requests' tasks on ``runner``: at most ``limit`` at once, each within ``timeout_s``."""

    def __init__(self, runner: Runner, *, limit: int, timeout_s: float, retry_after_s: int = 5) -> None:
        self.runner = runner
        self.limit = limit
        self.timeout_s = timeout_s
        self._retry_after = retry_after_s
        self.running = 0

    async def run(
        self, fn: Callable[..., T], /, *args: Any, disconnected: Callable[[], Awaitable[bool]] | None = None, **kw: Any
    ) -> T:
        """``fn(*args, **kw)`` on the runner; ``429``/``504`` as above; cancelled when ``disconnected()``."""
        if self.running >= self.limit:
            raise ApiError(
                429,
                f"{self.running} synchronous requests are computing (limit {self.limit}, SQUEAL_MAX_SYNC_REQUESTS); "
                "retry later, or submit the work as a study",
                {"Retry-After": str(self._retry_after)},
            )
        self.running += 1
        loop = asyncio.get_running_loop()
        try:
            future = self.runner.submit(fn, *args, **kw)
        except BaseException:
            self.running -= 1
            raise

        def _free(_f: concurrent.futures.Future[T]) -> None:
            loop.call_soon_threadsafe(self._release)

        future.add_done_callback(_free)
        result = asyncio.wrap_future(future)
        watch = asyncio.create_task(_until_disconnected(disconnected)) if disconnected is not None else None
        waiting: set[asyncio.Future[Any]] = {result} | ({watch} if watch is not None else set())
        try:
            done, _ = await asyncio.wait(waiting, timeout=self.timeout_s, return_when=asyncio.FIRST_COMPLETED)
        finally:
            if watch is not None:
                watch.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await watch
        if result in done:
            return result.result()
        future.cancel()  # dropped if it has not started; a running task ends by itself
        result.cancel()
        if watch is not None and watch in done:
            raise ApiError(499, "the client disconnected; the request's work was dropped")
        raise ApiError(
            504,
            f"the request took longer than {self.timeout_s:g} s (SQUEAL_SYNC_TIMEOUT_S); make it smaller "
            "or submit it as a study",
        )

    def _release(self) -> None:
        self.running -= 1


async def _until_disconnected(disconnected: Callable[[], Awaitable[bool]] | None) -> None:
    assert disconnected is not None
    while not await disconnected():
        await asyncio.sleep(0.2)
