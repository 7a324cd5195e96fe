"""Runners: where worker tasks (plain picklable core functions) execute.

A runner has one method, :meth:`Runner.submit`, returning a
:class:`concurrent.futures.Future` (like an executor). Three exist:

- :class:`ProcessRunner` — a local process pool (the default);
- :class:`DaskRunner` — a Dask distributed cluster (``SQUEAL_DASK_SCHEDULER``);
- :class:`InlineRunner` — one thread inside the service (tests).

Only the service process touches the database; tasks receive parameters and
return results.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import operator
import os
import threading
from collections.abc import Callable, Iterator
from typing import Any, Protocol, TypeVar

from ..settings import Settings

__all__ = ["DaskRunner", "InlineRunner", "ProcessRunner", "Runner", "open_runner", "ping"]

T = TypeVar("T")


class Runner(Protocol):
    """Something that runs a picklable function somewhere and hands back a future."""

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)``; the future holds its result or exception."""
        ...


class InlineRunner:
    """Run tasks one at a time in a thread of the service process (for tests)."""

    def __init__(self) -> None:
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="squeal-inline")
        self.parallelism = 1

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` on the runner's thread."""
        return self._pool.submit(fn, *args, **kwargs)

    def close(self) -> None:
        """Stop the thread (pending tasks are cancelled)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class ProcessRunner:
    """Run tasks in a local pool of ``workers`` processes (started with ``spawn``, niceness +10)."""

    def __init__(self, workers: int) -> None:
        self._workers = workers
        self._lock = threading.Lock()
        self._pool = self._new_pool()
        self.parallelism = workers

    def _new_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        # Workers run at a lower priority so that the API stays responsive while they compute.
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=self._workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=os.nice,
            initargs=(10,),
        )

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` on the pool (a broken pool is replaced)."""
        with self._lock:
            try:
                return self._pool.submit(fn, *args, **kwargs)
            except concurrent.futures.process.BrokenProcessPool:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                return self._pool.submit(fn, *args, **kwargs)

    def close(self) -> None:
        """Stop the worker processes (pending tasks are cancelled)."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class DaskRunner:
    """Run tasks on a Dask distributed cluster through a client connected to ``address``."""

    def __init__(self, address: str, *, timeout_s: float = 10.0) -> None:
        from distributed import Client

        try:
            self._client = Client(address, timeout=timeout_s, set_as_default=False)
        except OSError as exc:
            raise ConnectionError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        nthreads = self._client.nthreads()
        self.parallelism = max(1, sum(nthreads.values()))

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` on the cluster; the Dask future is bridged to a standard one."""
        out: concurrent.futures.Future[T] = concurrent.futures.Future()
        dask_future = self._client.submit(fn, *args, pure=False, **kwargs)

        def _done(f: Any) -> None:
            if not out.set_running_or_notify_cancel():
                return
            try:
                out.set_result(f.result())
            except BaseException as exc:
                out.set_exception(exc)

        def _cancel(f: concurrent.futures.Future[T]) -> None:
            if f.cancelled():
                dask_future.cancel()

        out.add_done_callback(_cancel)
        dask_future.add_done_callback(_done)
        return out

    def close(self) -> None:
        """Disconnect from the cluster."""
        self._client.close()


def ping(runner: Runner, timeout_s: float = 10.0) -> None:
    """Run a trivial task on ``runner``; raise when it does not answer in time."""
    if runner.submit(operator.add, 20, 22).result(timeout=timeout_s) != 42:
        raise RuntimeError("the runner answered a wrong result")


@contextlib.contextmanager
def open_runner(settings: Settings) -> Iterator[InlineRunner | ProcessRunner | DaskRunner]:
    """Create the runner ``settings`` ask for and close it afterwards."""
    kind = settings.runner_kind()
    runner: InlineRunner | ProcessRunner | DaskRunner
    if kind == "dask":
        if not settings.dask_scheduler:
            raise ValueError("SQUEAL_RUNNER=dask needs SQUEAL_DASK_SCHEDULER (e.g. tcp://scheduler:8786)")
        runner = DaskRunner(settings.dask_scheduler)
    elif kind == "process":
        runner = ProcessRunner(settings.workers)
    else:
        runner = InlineRunner()
    try:
        yield runner
    finally:
        runner.close()
