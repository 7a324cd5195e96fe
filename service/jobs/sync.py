"""The synchronous endpoints' share of the runner: a concurrency cap, a time limit, cancellation.

``POST /v1/analyses``, ``/v1/sweeps`` and ``/v1/sensitivity`` compute while the client waits, on the
same runner as the studies. :class:`SyncWork` admits at most ``limit`` of them at once (``429``
beyond, with ``Retry-After``), answers ``504`` when one takes longer than ``timeout_s``, and drops
the work of a client that disconnects.

Dropping work: a task that has not started is cancelled. A task that is running stops too when it
takes a *stop token* (a keyword argument ``stop_token``: the path of a file that exists while its
request wants the answer; :func:`.tasks.sweep_task` looks between its batches of friction
coefficients): the request deletes the file, and the task raises :class:`.tasks.SyncStoppedError`
at its next look. The token needs a runner on this host (the process pool, or inline); on a Dask
cluster a running task still runs to its end. A slot is freed only when its task has really
stopped, so the cap always bounds the workers that synchronous requests hold and studies and
``/readyz`` keep the rest.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import os
import tempfile
from collections.abc import Awaitable, Callable
from typing import Any, Literal, TypeVar, cast

from ..errors import ApiError
from .runners import Runner
from .tasks import SyncStoppedError, check_stop_token

__all__ = ["SyncWork", "with_field"]

T = TypeVar("T")
Reason = Literal["disconnected", "timeout"]

log = logging.getLogger("squeal.service.sync")


class SyncWork:
    """Run synchronous requests' tasks on ``runner``: at most ``limit`` at once, each within ``timeout_s``.

    Attributes
    ----------
    running
        Tasks holding a slot now.
    abandoned
        Requests given up, by reason (``disconnected``: the client went away; ``timeout``: ``504``).
    stopped
        Of those, tasks that stopped before their end (cancelled before they started, or stopped by
        their stop token), by reason.
    """

    def __init__(self, runner: Runner, *, limit: int, timeout_s: float, retry_after_s: int = 5) -> None:
        self.runner = runner
        self.limit = limit
        self.timeout_s = timeout_s
        self._retry_after = retry_after_s
        self.running = 0
        self.abandoned: dict[str, int] = {"disconnected": 0, "timeout": 0}
        self.stopped: dict[str, int] = {"disconnected": 0, "timeout": 0}

    async def run(
        self,
        fn: Callable[..., T],
        /,
        *args: Any,
        disconnected: Callable[[], Awaitable[bool]] | None = None,
        stoppable: bool = False,
        **kw: Any,
    ) -> T:
        """``fn(*args, **kw)`` on the runner; ``429``/``504`` as above; dropped when ``disconnected()``.

        With ``stoppable``, ``fn`` takes the keyword ``stop_token`` (a path, or ``None`` when the
        runner is on other hosts) and stops when that file is gone.
        """
        if self.running >= self.limit:
            raise ApiError(
                429,
                f"{self.running} synchronous requests are computing (limit {self.limit}, SQUEAL_MAX_SYNC_REQUESTS); "
                "retry later, or submit the work as a study",
                {"Retry-After": str(self._retry_after)},
            )
        self.running += 1
        loop = asyncio.get_running_loop()
        token: str | None = None
        abandoned: list[Reason] = []
        try:
            if stoppable:
                token = _new_token() if self.runner.same_host else None
                kw = {**kw, "stop_token": token}
            future = self.runner.submit(fn, *args, **kw)
        except BaseException:
            self.running -= 1
            _drop_token(token)
            raise

        def _free(f: concurrent.futures.Future[T]) -> None:
            _drop_token(token)
            stopped = f.cancelled() or isinstance(f.exception(), SyncStoppedError)
            loop.call_soon_threadsafe(self._release, abandoned[0] if abandoned and stopped else None, f)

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
        reason: Reason = "disconnected" if watch is not None and watch in done else "timeout"
        abandoned.append(reason)
        self.abandoned[reason] += 1
        future.cancel()  # dropped if it has not started
        _drop_token(token)  # a running task that takes the token stops at its next look
        result.cancel()
        if reason == "disconnected":
            raise ApiError(499, "the client disconnected; the request's work was dropped")
        raise ApiError(
            504,
            f"the request took longer than {self.timeout_s:g} s (SQUEAL_SYNC_TIMEOUT_S); make it smaller "
            "or submit it as a study",
        )

    def _release(self, stopped: Reason | None, future: concurrent.futures.Future[Any]) -> None:
        self.running -= 1
        if stopped is not None:
            self.stopped[stopped] += 1
            exc = None if future.cancelled() else future.exception()
            how = f"stopped {exc}" if exc is not None else "dropped before it started"
            log.info("synchronous work abandoned (%s): %s; its slot is free", stopped, how)


def with_field(fn: Callable[..., T], params: Any, /, *args: Any, modulus_pa: Any = None, **kw: Any) -> T:
    """``fn(params, *args, modulus_pa=E, **kw)`` on a worker, ``E`` generated there from a field specification.

    ``modulus_pa`` is ``None`` (homogeneous), an array, or a
    :class:`squeal_model.field_source.FieldSpec` (a random field, an uploaded file's bytes): the
    service checks a request's field and the worker draws or parses it, after the synchronous
    requests' cap and within their time limit (the stop token is looked at before and after).
    A correlated field drawn with a ``field_tolerance`` adds its tolerance and covariance error
    bound to the result's JSON (spec section 11 amendment).
    """
    from squeal_model.field_source import CorrelatedField, FieldSpec

    report: dict[str, float] = {}
    if isinstance(modulus_pa, FieldSpec):
        token = kw.get("stop_token")
        check_stop_token(token)
        if isinstance(modulus_pa, CorrelatedField) and modulus_pa.field_tolerance:
            modulus_pa, report = modulus_pa.modulus_and_report(params)
        else:
            modulus_pa = modulus_pa.modulus(params)
        check_stop_token(token, "after it generated its field")
    result = fn(params, *args, modulus_pa=modulus_pa, **kw)
    if report:
        return cast(T, _Reported(result, report))
    return result


class _Reported:
    """A result whose JSON mapping gets a field report's keys besides its own."""

    def __init__(self, result: Any, report: dict[str, float]) -> None:
        self.result = result
        self.report = report

    def to_dict(self) -> dict[str, Any]:
        """The result's mapping and the report's keys."""
        d: dict[str, Any] = self.result.to_dict()
        return {**d, **self.report}


def _new_token() -> str:
    fd, path = tempfile.mkstemp(prefix="squeal-sync-", suffix=".token")
    os.close(fd)
    return path


def _drop_token(token: str | None) -> None:
    if token is not None:
        with contextlib.suppress(OSError):
            os.unlink(token)


async def _until_disconnected(disconnected: Callable[[], Awaitable[bool]] | None) -> None:
    assert disconnected is not None
    while not await disconnected():
        await asyncio.sleep(0.2)
