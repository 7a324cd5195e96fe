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
import logging
import multiprocessing
import operator
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, Protocol, TypeVar

from ..settings import Settings

__all__ = ["DaskRunner", "InlineRunner", "ProcessRunner", "Runner", "open_runner", "ping"]

T = TypeVar("T")

log = logging.getLogger("squeal.service.jobs")


class Runner(Protocol):
    """Something that runs a picklable function somewhere and hands back a future."""

    @property
    def parallelism(self) -> int:
        """Tasks it runs at once now (read often: keep it cheap)."""
        ...

    @property
    def shares_files(self) -> bool:
        """Whether its tasks run in other processes of this host (large inputs can go as files)."""
        ...

    @property
    def same_host(self) -> bool:
        """Whether its tasks run on this host (they see its files: stop tokens of :mod:`.sync`)."""
        ...

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)``; the future holds its result or exception."""
        ...


class InlineRunner:
    """Run tasks one at a time in a thread of the service process (for tests)."""

    def __init__(self) -> None:
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="squeal-inline")
        self.parallelism = 1
        self.shares_files = False  # same process: arguments are passed, not pickled
        self.same_host = True

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` on the runner's thread."""
        return self._pool.submit(fn, *args, **kwargs)

    def close(self) -> None:
        """Stop the thread (pending tasks are cancelled)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.25)
    os._exit(1)  # the service died (even by kill -9): do not live on as an orphan


def _init_worker(parent: int) -> None:
    """Initializer of a pool worker: lower priority, and exit when the service process is gone."""
    os.nice(10)  # workers run at a lower priority so that the API stays responsive while they compute
    threading.Thread(target=_watch_parent, args=(parent,), name="squeal-parent-watch", daemon=True).start()


class _Resubmitted(concurrent.futures.Future[T]):
    """The future of a task that may be resubmitted: cancelled only while its current attempt is.

    A task that has started in a worker cannot be cancelled, so neither can this future (its
    callers, e.g. the synchronous requests' cap, rely on a cancelled task not running).
    """

    def __init__(self) -> None:
        super().__init__()
        self.current: list[concurrent.futures.Future[T]] = []
        self.cancel_requested = False

    def cancel(self) -> bool:
        self.cancel_requested = True
        for inner in list(self.current):
            if not inner.cancel():
                return False
        return super().cancel()


class ProcessRunner:
    """Run tasks in a local pool of ``workers`` processes (started with ``spawn``, niceness +10).

    A worker that dies (killed, out of memory) breaks the whole pool and fails every task in it
    with ``BrokenProcessPool``: the runner then replaces the pool and resubmits those tasks, up to
    ``retries`` times per task (a task that kills its worker every time fails in the end). Workers
    exit by themselves when the service process dies.
    """

    def __init__(self, workers: int, *, retries: int = 3) -> None:
        self._workers = workers
        self._retries = retries
        self._lock = threading.Lock()
        self._pool = self._new_pool()
        self.parallelism = workers
        self.shares_files = True
        self.same_host = True
        self.pools_replaced = 0
        self._closed = False
        self._repairer = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="squeal-pool-repair")

    def _new_pool(self) -> concurrent.futures.ProcessPoolExecutor:
        return concurrent.futures.ProcessPoolExecutor(
            max_workers=self._workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_worker,
            initargs=(os.getpid(),),
        )

    def _replace(self, broken: concurrent.futures.ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is broken and not self._closed:
                log.warning("a worker process died; replacing the process pool and resubmitting its tasks")
                broken.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new_pool()
                self.pools_replaced += 1

    def _pool_submit(
        self, fn: Callable[..., T], args: Any, kwargs: Any
    ) -> tuple[concurrent.futures.ProcessPoolExecutor, concurrent.futures.Future[T]]:
        while True:
            with self._lock:
                if self._closed:
                    raise RuntimeError("the process pool is closed")
                pool = self._pool
                try:
                    return pool, pool.submit(fn, *args, **kwargs)
                except concurrent.futures.process.BrokenProcessPool:
                    pass
            self._replace(pool)

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` on the pool; resubmitted when a worker dies under it."""
        out: _Resubmitted[T] = _Resubmitted()
        current = out.current

        def attempt(n: int) -> None:
            pool, inner = self._pool_submit(fn, args, kwargs)
            current[:] = [inner]

            def done(f: concurrent.futures.Future[T]) -> None:
                if f.cancelled():
                    if out.cancel_requested:
                        out.cancel()
                    elif n < self._retries:
                        # Cancelled by the pool, not by the caller (a broken pool shut down while it is
                        # replaced): run it again, or a chunk reported cancelled would stall its study.
                        self._repairer.submit(resubmit, n + 1)
                    elif out.set_running_or_notify_cancel():
                        out.set_exception(RuntimeError(f"the task was cancelled by its process pool {n + 1} times"))
                    return
                exc = f.exception()
                if isinstance(exc, concurrent.futures.process.BrokenProcessPool) and n < self._retries:
                    # This runs on the broken pool's own management thread: repair from another one.
                    self._repairer.submit(retry, pool, n + 1)
                    return
                if not out.set_running_or_notify_cancel():
                    return
                if exc is not None:
                    out.set_exception(exc)
                else:
                    out.set_result(f.result())

            inner.add_done_callback(done)

        def retry(broken: concurrent.futures.ProcessPoolExecutor, n: int) -> None:
            self._replace(broken)
            resubmit(n)

        def resubmit(n: int) -> None:
            if out.cancelled():
                return
            try:
                attempt(n)
            except RuntimeError as exc:  # closed meanwhile
                if out.set_running_or_notify_cancel():
                    out.set_exception(exc)

        def cancel(f: concurrent.futures.Future[T]) -> None:
            if f.cancelled():
                for inner in current:
                    inner.cancel()

        out.add_done_callback(cancel)
        attempt(0)
        return out

    def close(self) -> None:
        """Stop the worker processes (pending tasks are cancelled)."""
        with self._lock:
            self._closed = True
            pool = self._pool
        pool.shutdown(wait=True, cancel_futures=True)
        self._repairer.shutdown(wait=True)


class DaskRunner:
    """Run tasks on a Dask distributed cluster through a client connected to ``address``.

    :attr:`parallelism` follows the cluster: a background thread counts the workers' threads
    (``Client.nthreads()``) every ``refresh_s`` seconds, so workers that join or leave after the
    service started change how many chunks it keeps in flight.
    """

    def __init__(self, address: str, *, timeout_s: float = 10.0, refresh_s: float = 2.0) -> None:
        from distributed import Client

        try:
            self._client = Client(address, timeout=timeout_s, set_as_default=False)
        except OSError as exc:
            raise ConnectionError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
        self._nthreads = self._count_threads()
        self.shares_files = False  # workers may run on other hosts
        self.same_host = False
        self._refresh_s = refresh_s
        self._closed = threading.Event()
        self._refresher = threading.Thread(target=self._refresh, name="squeal-dask-nthreads", daemon=True)
        self._refresher.start()

    def _count_threads(self) -> int:
        return sum(self._client.nthreads().values())

    def _refresh(self) -> None:
        while not self._closed.wait(self._refresh_s):
            try:
                self._nthreads = self._count_threads()
            except Exception as exc:  # the scheduler is away for a moment: keep the last count
                if not self._closed.is_set():
                    log.debug("cannot count the Dask workers' threads: %s", exc)

    @property
    def parallelism(self) -> int:
        """Threads of the cluster's workers at the last count (at least 1)."""
        return max(1, self._nthreads)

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
        self._closed.set()
        self._refresher.join(timeout=self._refresh_s + 10.0)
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
