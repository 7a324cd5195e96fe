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
import operator
import threading
from collections.abc import Callable, Iterator
from typing import Any, Protocol, TypeVar

from ..settings import Settings
from .pool import WorkerPool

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

    def submit_for(
        self, owner: str, fn: Callable[..., T], /, *args: Any, **kwargs: Any
    ) -> concurrent.futures.Future[T]:
        """:meth:`submit` on behalf of ``owner`` (a runner that can shares its workers fairly between owners)."""
        ...

    def stop(self, future: concurrent.futures.Future[Any]) -> None:
        """Stop the task of ``future`` if the runner can (cancel it, or end it while it runs)."""
        ...

    def check(self) -> None:
        """Raise when the runner cannot run tasks (cheap; does not wait for a free worker)."""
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

    def submit_for(
        self, owner: str, fn: Callable[..., T], /, *args: Any, **kwargs: Any
    ) -> concurrent.futures.Future[T]:
        """:meth:`submit` (one thread: no sharing to arrange)."""
        return self._pool.submit(fn, *args, **kwargs)

    def stop(self, future: concurrent.futures.Future[Any]) -> None:
        """Cancel the task if it has not started (a running one ends by itself)."""
        future.cancel()

    def check(self) -> None:
        """Always ready."""

    def close(self) -> None:
        """Stop the thread (pending tasks are cancelled)."""
        self._pool.shutdown(wait=False, cancel_futures=True)


class ProcessRunner:
    """Run tasks in the service's own pool of ``workers`` processes (:class:`.pool.WorkerPool`).

    Tasks are queued per owner and the workers taken in turn; a worker that dies (killed, out of
    memory) costs only its own task, which runs again up to ``retries`` times (a task that kills
    its worker every time fails in the end, with a message saying so); each worker lives under an
    address-space limit of ``memory_limit_mb``; workers exit by themselves when the service
    process dies, and are killed (their work abandoned) when the runner closes.
    """

    def __init__(self, workers: int, *, retries: int = 3, memory_limit_mb: int | None = None) -> None:
        limit = memory_limit_mb * 2**20 if memory_limit_mb else None
        self.pool = WorkerPool(workers, retries=retries, memory_limit_bytes=limit)
        self.parallelism = workers
        self.shares_files = True
        self.same_host = True

    def submit(self, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` in the shared lane (``owner`` ``""``)."""
        return self.pool.submit("", fn, *args, **kwargs)

    def submit_for(
        self, owner: str, fn: Callable[..., T], /, *args: Any, **kwargs: Any
    ) -> concurrent.futures.Future[T]:
        """Schedule ``fn(*args, **kwargs)`` in ``owner``'s lane (owners share the workers in turn)."""
        return self.pool.submit(owner, fn, *args, **kwargs)

    def stop(self, future: concurrent.futures.Future[Any]) -> None:
        """Cancel the task if it waits; kill its worker (replaced at once) if it runs."""
        self.pool.stop(future)

    def check(self) -> None:
        """Raise unless the pool has a live worker (busy ones count: readiness needs no free worker)."""
        self.pool.check()

    def close(self) -> None:
        """Kill the worker processes; queued and running tasks fail (their work is abandoned)."""
        self.pool.close()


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

    def submit_for(
        self, owner: str, fn: Callable[..., T], /, *args: Any, **kwargs: Any
    ) -> concurrent.futures.Future[T]:
        """:meth:`submit` (the Dask scheduler places the tasks)."""
        return self.submit(fn, *args, **kwargs)

    def stop(self, future: concurrent.futures.Future[Any]) -> None:
        """Cancel the task (Dask releases it; a running one's result is dropped)."""
        future.cancel()

    def check(self) -> None:
        """Raise unless the scheduler answers and has worker threads."""
        if self._count_threads() < 1:
            raise RuntimeError("the Dask cluster has no workers")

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
        runner = ProcessRunner(settings.workers, memory_limit_mb=settings.worker_memory_mb or None)
    else:
        runner = InlineRunner()
    try:
        yield runner
    finally:
        runner.close()
