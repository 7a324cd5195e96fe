"""The service's own process pool: fair between owners, each worker under a memory limit, stoppable.

Why not :class:`concurrent.futures.ProcessPoolExecutor`: one dead worker breaks its whole pool
(every task in it fails, and CPython 3.11's pool can lose a task submitted while it breaks, which
left a study ``running`` for ever); it hands tasks to its workers' queue early, where they can no
longer be cancelled; it runs its queue first come first served (one key's study held every worker
while another key's 13 ms analysis waited 120 s); and its shutdown waits for running tasks.

Here every worker is one ``spawn`` process with its own pipe, and one dispatcher thread:

- hands a task to a worker only when that worker is idle, so a task that has not started is
  always still in this pool's queue and can be cancelled;
- takes the next task from the owner (e.g. the API key) with the fewest tasks running, in turn
  among equals: each owner gets an equal share of the workers while others wait;
- sees a worker die (``kill -9``, out of memory): only that worker's task is run again (up to
  ``retries`` times, then it fails with a message saying so) and a new worker is started;
- stops a running task on request (:meth:`WorkerPool.stop`: its worker is killed and replaced);
- on :meth:`WorkerPool.close` kills the workers at once (running work is abandoned: the studies'
  chunks that had not been stored are recomputed at the next start).

Workers run at niceness +10, in their own process group (a signal to the server's group, e.g.
``Ctrl-C`` or ``kill -TERM -PGID``, is the server's to handle: it stops them itself), ignore
``SIGINT``, exit when the server process is gone (even after ``kill -9``), and live under
``RLIMIT_AS`` (``memory_limit_bytes``): a task that needs more fails with
:class:`WorkerMemoryError`, the worker and the server live on.
"""

from __future__ import annotations

import collections
import concurrent.futures
import contextlib
import logging
import multiprocessing
import multiprocessing.connection
import os
import pickle
import resource
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

__all__ = ["TaskStoppedError", "WorkerDiedError", "WorkerMemoryError", "WorkerPool"]

T = TypeVar("T")

log = logging.getLogger("squeal.service.jobs")


class WorkerMemoryError(Exception):
    """A task needed more memory than a worker may use (``SQUEAL_WORKER_MEMORY_MB``)."""


class WorkerDiedError(Exception):
    """A task's worker process died every time it ran the task."""


class TaskStoppedError(Exception):
    """A running task was stopped on request (:meth:`WorkerPool.stop`)."""


# ----------------------------------------------------------------------------- worker side


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(0.25)
    os._exit(1)  # the service died (even by kill -9): do not live on as an orphan


def _limit_text(limit: int | None) -> str:
    return f"{limit // 2**20} MB" if limit else "no limit"


def _worker_main(conn: multiprocessing.connection.Connection, parent: int, memory_limit: int | None) -> None:
    """A worker: read ``(fn, args, kwargs)``, answer ``("ok", result)`` or ``("err", exception)``."""
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not inherited as ignored: the pool may terminate us
    os.nice(10)  # the API stays responsive while workers compute
    threading.Thread(target=_watch_parent, args=(parent,), name="squeal-parent-watch", daemon=True).start()
    if memory_limit:
        resource.setrlimit(resource.RLIMIT_AS, (memory_limit, memory_limit))
    conn.send_bytes(pickle.dumps(("ready", os.getpid())))
    while True:
        try:
            data = conn.recv_bytes()
        except (EOFError, OSError):
            os._exit(0)
        reply: tuple[str, Any]
        try:
            fn, args, kwargs = pickle.loads(data)
            del data
            reply = ("ok", fn(*args, **kwargs))
        except BaseException as exc:
            # a C++ library (OpenTURNS) reports a failed allocation as RuntimeError("... bad_alloc")
            if isinstance(exc, MemoryError) or (isinstance(exc, RuntimeError) and "bad_alloc" in str(exc)):
                reply = (
                    "err",
                    WorkerMemoryError(
                        f"the task needed more memory than a worker may use ({_limit_text(memory_limit)}, "
                        "SQUEAL_WORKER_MEMORY_MB); make the request smaller"
                    ),
                )
            else:
                reply = ("err", exc)
        try:
            out = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except MemoryError:
            out = pickle.dumps(("err", WorkerMemoryError("the task's result did not fit in a worker's memory")))
        except Exception as exc:
            out = pickle.dumps(("err", RuntimeError(f"the task's result could not be sent: {exc!r}")))
        del reply
        conn.send_bytes(out)
        del out


# ----------------------------------------------------------------------------- service side


@dataclass(eq=False)
class _Task:
    fn: Callable[..., Any]
    args: tuple[Any, ...]
    kwargs: dict[str, Any]
    owner: str
    future: concurrent.futures.Future[Any] = field(default_factory=concurrent.futures.Future)
    attempts: int = 0
    started: bool = False
    stop_requested: bool = False


@dataclass(eq=False)
class _Worker:
    proc: Any  # multiprocessing.context.SpawnProcess
    conn: multiprocessing.connection.Connection
    ready: bool = False
    task: _Task | None = None
    killed: bool = False  # by us (stop or close), not a crash
    since: float = field(default_factory=time.monotonic)


class WorkerPool:
    """``workers`` spawn processes fed by one dispatcher thread (see the module docstring).

    Parameters
    ----------
    workers
        Worker processes.
    retries
        Times a task is run again after its worker died under it.
    memory_limit_bytes
        ``RLIMIT_AS`` of every worker (``None``: no limit).
    """

    def __init__(self, workers: int, *, retries: int = 3, memory_limit_bytes: int | None = None) -> None:
        self.workers = workers
        self.retries = retries
        self.memory_limit_bytes = memory_limit_bytes
        self.deaths = 0  # workers that died under a task or at start (not stopped by us)
        self._ctx = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._lanes: collections.OrderedDict[str, collections.deque[_Task]] = collections.OrderedDict()
        self._pool: list[_Worker] = []
        self._closed = False
        self._start_failures = 0
        self._next_spawn_at = 0.0
        self._served: dict[str, int] = {}  # owner -> when it was last given a worker
        self._ticks = 0
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_w, False)
        for _ in range(workers):
            self._pool.append(self._spawn())
        self._thread = threading.Thread(target=self._loop, name="squeal-pool", daemon=True)
        self._thread.start()

    # -- public

    def submit(self, owner: str, fn: Callable[..., T], /, *args: Any, **kwargs: Any) -> concurrent.futures.Future[T]:
        """Queue ``fn(*args, **kwargs)`` in ``owner``'s lane; the future holds its result or exception.

        The future can be cancelled until a worker takes the task; after that, :meth:`stop` ends it.
        """
        task = _Task(fn, args, kwargs, owner)
        with self._lock:
            if self._closed:
                raise RuntimeError("the worker pool is closed")
            self._lanes.setdefault(owner, collections.deque()).append(task)
        self._wake()
        return task.future

    def stop(self, future: concurrent.futures.Future[Any]) -> None:
        """Stop the task of ``future``: cancelled if queued, its worker killed (and replaced) if running."""
        if future.cancel():
            return
        with self._lock:
            for w in self._pool:
                if w.task is not None and w.task.future is future and not w.killed:
                    w.task.stop_requested = True
                    w.killed = True
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(w.proc.pid, signal.SIGKILL)
                    log.info("stopping a running task: its worker %d is killed and replaced", w.proc.pid)

    def check(self) -> None:
        """Raise unless the dispatcher runs and some worker is alive (busy or not)."""
        if not self._thread.is_alive():
            raise RuntimeError("the worker pool's dispatcher has stopped")
        with self._lock:
            alive = sum(1 for w in self._pool if w.proc.is_alive() and not w.killed)
            failures = self._start_failures
        if alive == 0 or failures >= 3:
            raise RuntimeError(f"no worker process is running ({failures} failed to start in a row)")

    @property
    def pids(self) -> list[int]:
        """Process ids of the current workers."""
        with self._lock:
            return [w.proc.pid for w in self._pool if w.proc.pid is not None]

    @property
    def running(self) -> int:
        """Tasks running in a worker now."""
        with self._lock:
            return sum(1 for w in self._pool if w.task is not None)

    @property
    def queued(self) -> int:
        """Tasks waiting for a worker (cancelled ones are not counted; they are dropped when reached)."""
        with self._lock:
            return sum(1 for q in self._lanes.values() for t in q if not t.future.cancelled())

    def close(self) -> None:
        """Kill the workers now; fail every queued or running task (``RuntimeError``)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            workers, self._pool = self._pool, []
            tasks = [t for q in self._lanes.values() for t in q] + [w.task for w in workers if w.task is not None]
            self._lanes.clear()
            for w in workers:
                w.killed = True
                with contextlib.suppress(ProcessLookupError, TypeError):
                    os.kill(w.proc.pid, signal.SIGKILL)
        self._wake()
        self._thread.join(timeout=30)
        for w in workers:
            w.proc.join(timeout=10)
            w.conn.close()
        for t in tasks:
            self._fail(t, RuntimeError("the service is stopping; the task was abandoned"))
        os.close(self._wake_r)
        os.close(self._wake_w)

    # -- dispatcher

    def _wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.write(self._wake_w, b"x")

    def _spawn(self) -> _Worker:
        parent, child = self._ctx.Pipe(duplex=True)
        proc = self._ctx.Process(
            target=_worker_main, args=(child, os.getpid(), self.memory_limit_bytes), name="squeal-worker", daemon=True
        )
        proc.start()
        child.close()
        return _Worker(proc=proc, conn=parent)

    @staticmethod
    def _fail(task: _Task, exc: BaseException) -> None:
        if not task.started and not task.future.set_running_or_notify_cancel():
            return
        task.started = True
        if not task.future.done():
            task.future.set_exception(exc)

    def _next_task(self) -> _Task | None:
        """The next task: from the owner with the fewest running tasks, in turn among equals.

        Cancelled tasks are dropped. So each owner gets an equal share of the workers while
        others wait, however many tasks it queued.
        """
        running = collections.Counter(w.task.owner for w in self._pool if w.task is not None)
        while self._lanes:
            # the least served now, and of those the one served longest ago
            owner = min(self._lanes, key=lambda o: (running[o], self._served.get(o, 0)))
            lane = self._lanes[owner]
            task = lane.popleft()
            if lane:
                self._lanes.move_to_end(owner)
            else:
                del self._lanes[owner]
            if task.started or task.future.set_running_or_notify_cancel():
                task.started = True
                self._ticks += 1
                self._served[owner] = self._ticks
                return task
        return None

    def _assign(self) -> list[tuple[_Worker, _Task]]:
        out = []
        for w in self._pool:
            if w.ready and w.task is None and not w.killed:
                task = self._next_task()
                if task is None:
                    break
                w.task = task
                out.append((w, task))
        return out

    def _loop(self) -> None:
        while True:
            with self._lock:
                if self._closed:
                    return
                self._respawn_locked()
                assigned = self._assign()
                pool = list(self._pool)
                missing = len(pool) < self.workers
            for w, task in assigned:
                try:
                    data = pickle.dumps((task.fn, task.args, task.kwargs), protocol=pickle.HIGHEST_PROTOCOL)
                except Exception as exc:
                    with self._lock:
                        w.task = None
                    self._fail(task, exc)
                    continue
                with contextlib.suppress(OSError):  # a worker that died meanwhile: its sentinel says so
                    w.conn.send_bytes(data)
            conns = {w.conn: w for w in pool}
            sentinels = {w.proc.sentinel: w for w in pool}
            timeout = max(0.05, self._next_spawn_at - time.monotonic()) if missing else None
            ready = multiprocessing.connection.wait([*conns, *sentinels, self._wake_r], timeout=timeout)
            if self._wake_r in ready:
                with contextlib.suppress(BlockingIOError, OSError):
                    os.read(self._wake_r, 4096)
            for obj in ready:
                if obj in conns:
                    self._receive(conns[obj])
            dead = [sentinels[obj] for obj in ready if obj in sentinels]
            dead += [w for w in pool if w not in dead and not w.proc.is_alive()]
            if dead:
                self._bury(dead)

    def _receive(self, w: _Worker) -> None:
        try:
            data = w.conn.recv_bytes()
        except (EOFError, OSError):
            return  # died: its sentinel tells
        try:
            kind, value = pickle.loads(data)
        except Exception as exc:
            kind, value = "err", RuntimeError(f"the task's answer could not be read: {exc!r}")
        del data
        with self._lock:
            if kind == "ready":
                w.ready = True
                self._start_failures = 0
                log.info("worker process %d is ready (%.1f s after its start)", w.proc.pid, time.monotonic() - w.since)
                return
            task, w.task = w.task, None
        if task is None or task.future.done():
            return
        if kind == "ok":
            task.future.set_result(value)
        else:
            task.future.set_exception(value)

    def _bury(self, dead: list[_Worker]) -> None:
        """Forget dead workers; run their tasks again, or fail them (replacements start next round)."""
        failures: list[tuple[_Task, BaseException]] = []
        with self._lock:
            if self._closed:
                return
            for w in dead:
                if w not in self._pool:
                    continue
                w.proc.join(timeout=5)
                w.conn.close()
                self._pool.remove(w)
                code = w.proc.exitcode
                how = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                task = w.task
                if not w.killed:
                    self.deaths += 1
                    if not w.ready:
                        self._start_failures += 1
                if task is None:
                    if not w.killed:
                        state = "while idle" if w.ready else "while starting"
                        log.warning("a worker process died (%s, pid %d) %s; starting another", how, w.proc.pid, state)
                elif task.stop_requested:
                    failures.append((task, TaskStoppedError("the task was stopped (its study was cancelled)")))
                elif task.attempts < self.retries:
                    task.attempts += 1
                    log.warning(
                        "a worker process died (%s, pid %d); starting another and running its task again "
                        "(attempt %d of %d)",
                        how,
                        w.proc.pid,
                        task.attempts + 1,
                        self.retries + 1,
                    )
                    self._lanes.setdefault(task.owner, collections.deque()).appendleft(task)
                    self._lanes.move_to_end(task.owner, last=False)
                else:
                    message = (
                        f"a worker process died each of the {task.attempts + 1} times it ran this task (last: "
                        f"{how}; killed, or out of memory: SQUEAL_WORKER_MEMORY_MB is "
                        f"{_limit_text(self.memory_limit_bytes)})"
                    )
                    failures.append((task, WorkerDiedError(message)))
            if self._start_failures >= 3:
                # Workers die as they start (e.g. a memory limit too small to import the model):
                # fail what waits instead of queueing it for ever, and start workers more slowly.
                message = (
                    f"worker processes exit as they start ({self._start_failures} in a row); is "
                    f"SQUEAL_WORKER_MEMORY_MB ({_limit_text(self.memory_limit_bytes)}) too small?"
                )
                failures += [(t, RuntimeError(message)) for q in self._lanes.values() for t in q]
                self._lanes.clear()
                self._next_spawn_at = time.monotonic() + min(30.0, 2.0 ** (self._start_failures - 3))
        for task, exc in failures:
            self._fail(task, exc)

    def _respawn_locked(self) -> None:
        if len(self._pool) < self.workers and time.monotonic() >= self._next_spawn_at:
            for _ in range(self.workers - len(self._pool)):
                self._pool.append(self._spawn())
