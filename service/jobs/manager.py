"""The job manager: drives studies on a runner and records every finished chunk and point.

Each active study has one asyncio task. It walks the grid points in order and
the chunks of ``chunk_samples`` samples of each point, submitting
:func:`.tasks.sample_chunk` tasks to the runner while a shared pool of slots
(twice the runner's current parallelism, read again whenever a slot is taken or
freed, so workers that join a Dask cluster are used at once) has room. Every
finished chunk is stored with its per-sample data before it counts as done, so a
restart (even after ``kill -9``) recomputes only the chunks that had not
finished; when all chunks of a point are stored the point is summarised
(:func:`.tasks.summarise_chunks`) on the runner and stored, and its chunks are
dropped.

The service process only moves bytes: the workers encode the per-sample arrays
and summarise points. Database calls run on one thread of the manager; chunks
that finish while a write is under way are stored together in the next
transaction (one commit for all of them). Nothing CPU-bound runs on the event loop.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import functools
import logging
import os
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, TypeVar

from squeal_model import SquealError, StudyPoint, make_params

from ..errors import DATABASE_ERRORS
from . import store
from .runners import Runner
from .specs import study_point
from .sync import SyncWork
from .tasks import sample_chunk, summarise_chunk_file, summarise_chunks
from .transient_tasks import summarise_transient_chunk_file, summarise_transient_chunks, transient_sample_chunk

__all__ = ["JobManager", "error_message"]

log = logging.getLogger("squeal.service.jobs")

T = TypeVar("T")


class _StoppedError(Exception):
    """The study is no longer running (cancelled meanwhile); stop quietly."""


def error_message(exc: BaseException) -> str:
    """A one-line message for a failed study."""
    if isinstance(exc, SquealError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


class _Rate:
    """Samples per second over a sliding window.

    :meth:`add` runs on the event loop and :meth:`per_second` on the thread rendering ``/metrics``:
    a lock guards the window.
    """

    def __init__(self, window_s: float = 10.0) -> None:
        self._window = window_s
        self._events: deque[tuple[float, int]] = deque()
        self._lock = threading.Lock()

    def add(self, n: int) -> None:
        with self._lock:
            self._events.append((time.monotonic(), n))

    def per_second(self) -> float:
        now = time.monotonic()
        with self._lock:
            while self._events and self._events[0][0] < now - self._window:
                self._events.popleft()
            total = sum(n for _, n in self._events)
        return total / self._window


async def _outcome(fut: concurrent.futures.Future[T]) -> T:
    """The result of an executor task; a task cancelled by the executor (not by us) is an error.

    A study's task group ignores a child that ends cancelled, so a chunk cancelled under it
    would leave the study ``running`` for ever; as an error it fails the study with a reason.
    """
    try:
        return await asyncio.wrap_future(fut)
    except asyncio.CancelledError:
        task = asyncio.current_task()
        if task is not None and task.cancelling():
            raise
        raise RuntimeError("the executor cancelled a task of this study") from None


class _Slots:
    """A semaphore whose size ``limit()`` is read again whenever a slot is requested or freed."""

    def __init__(self, limit: Callable[[], int]) -> None:
        self._limit = limit
        self.used = 0
        self._waiters: deque[asyncio.Future[None]] = deque()

    async def acquire(self) -> None:
        """Take a slot, waiting while all are in use."""
        if not self._waiters and self.used < self._limit():
            self.used += 1
            return
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiters.append(fut)
        self._grant()
        try:
            await fut
        except BaseException:
            if fut.done() and not fut.cancelled():
                self.release()  # granted, but the waiter was cancelled meanwhile: hand the slot on
            else:
                with contextlib.suppress(ValueError):
                    self._waiters.remove(fut)
            raise

    def release(self) -> None:
        """Free a slot."""
        self.used -= 1
        self._grant()

    def _grant(self) -> None:
        limit = self._limit()
        while self._waiters and self.used < limit:
            fut = self._waiters.popleft()
            if not fut.done():
                self.used += 1
                fut.set_result(None)


class _Once:
    """Call ``fn`` on the first call only."""

    def __init__(self, fn: Callable[[], None]) -> None:
        self._fn: Callable[[], None] | None = fn

    def __call__(self) -> None:
        fn, self._fn = self._fn, None
        if fn is not None:
            fn()

    def on_done(self, _task: asyncio.Task[None]) -> None:
        """As a task's done callback."""
        self()


class _ChunkWriter:
    """Store finished chunks; chunks that arrive while a write runs share the next transaction."""

    def __init__(self, save: Callable[[list[store.ChunkData]], set[str]], db: Callable[..., Any]) -> None:
        self._save = save
        self._db = db
        self._pending: list[tuple[store.ChunkData, asyncio.Future[bool]]] = []
        self._task: asyncio.Task[None] | None = None

    async def save(self, chunk: store.ChunkData) -> bool:
        """Store ``chunk`` (committed when this returns); ``False`` when its study is not running."""
        fut: asyncio.Future[bool] = asyncio.get_running_loop().create_future()
        self._pending.append((chunk, fut))
        if self._task is None:
            self._task = asyncio.create_task(self._drain(), name="squeal-chunk-writer")
        return await asyncio.shield(fut)

    async def _drain(self) -> None:
        try:
            while self._pending:
                batch, self._pending = self._pending, []
                try:
                    stored = await self._db(self._save, [c for c, _ in batch])
                    outcomes: list[bool | BaseException] = [c.study_id in stored for c, _ in batch]
                except Exception:
                    # Isolate the failure: store the chunks one by one, each with its own outcome.
                    outcomes = []
                    for c, _ in batch:
                        try:
                            outcomes.append(c.study_id in await self._db(self._save, [c]))
                        except Exception as exc:
                            outcomes.append(exc)
                for (_, fut), outcome in zip(batch, outcomes, strict=True):
                    if fut.done():
                        continue
                    if isinstance(outcome, BaseException):
                        fut.set_exception(outcome)
                    else:
                        fut.set_result(outcome)
        finally:
            self._task = None
            for _, fut in self._pending:
                fut.cancel()
            self._pending = []

    async def stop(self) -> None:
        """Wait for the write under way (pending chunks are dropped; they are recomputed later)."""
        if self._task is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._task


class JobManager:
    """Run the service's studies on ``runner``, recording progress through :mod:`.store`.

    Parameters
    ----------
    sessions
        Session factory of the service database.
    runner
        Where the sample tasks run; twice its current ``parallelism`` chunks are kept in flight.
    sync_limit, sync_timeout_s
        The synchronous endpoints' concurrency cap and time limit (:class:`.sync.SyncWork`).
    db_retry_s
        How long a database call is tried again while the database is away (:meth:`_db`).
    on_write
        Called with a study's id on the database thread after each committed write of that study
        (the app refreshes its status snapshot).
    save_chunks_with
        Runs each transaction that stores chunks, given it and the ``(point index, samples)`` of
        the chunks of each study, and keeps the status snapshots (:meth:`.reads.StudyReads.save_chunks`);
        ``on_write`` is called after those transactions when it is ``None``.
    """

    def __init__(
        self,
        sessions: store.Sessions,
        runner: Runner,
        *,
        on_write: Callable[[str], None] | None = None,
        save_chunks_with: Callable[[Callable[[], set[str]], dict[str, list[tuple[int, int]]]], set[str]] | None = None,
        sync_limit: int = 1,
        sync_timeout_s: float = 120.0,
        db_retry_s: float = 600.0,
    ) -> None:
        self._sessions = sessions
        self.runner = runner
        self.sync = SyncWork(runner, limit=sync_limit, timeout_s=sync_timeout_s)
        self._on_write = on_write
        self._save_chunks_with = save_chunks_with
        self._slots: dict[int, _Slots] = {}  # per API key: one key's studies cannot take every slot
        self._stopping = False
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._db_thread = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="squeal-db")
        self._writer = _ChunkWriter(self._save_chunks, self._db)
        self.samples_total = 0
        self.rate = _Rate()
        self._db_warned = 0.0
        self._db_retry_s = db_retry_s

    def chunks_in_flight_limit(self) -> int:
        """Chunks one API key keeps in flight now: twice the runner's current parallelism.

        Each key has its own slots; the runner shares its workers between the keys in turn
        (:class:`.pool.WorkerPool`), so a key's large study cannot hold every worker while
        another key's work waits.
        """
        return max(1, 2 * self.runner.parallelism)

    def _key_slots(self, key_id: int) -> _Slots:
        slots = self._slots.get(key_id)
        if slots is None:
            slots = self._slots[key_id] = _Slots(self.chunks_in_flight_limit)
        return slots

    @property
    def chunks_in_flight(self) -> int:
        """Chunks submitted to the runner and not yet returned (all keys)."""
        return sum(s.used for s in self._slots.values())

    async def _db(self, fn: Callable[..., T], /, *args: Any) -> T:
        """Run ``fn(*args)`` on the manager's database thread; wait for a database that is away.

        Every call is one transaction, rolled back when the database goes away under it, so it is
        tried again (every 0.5 s, backing off to 5 s) until the database answers: a study waits out
        a database restart and goes on where its last commit left it. It stops waiting when it
        is cancelled (``DELETE``, shutdown), and gives up after ``db_retry_s`` (the error is raised:
        the study fails if its failure can be written, else it resumes at the next start).
        """
        loop = asyncio.get_running_loop()
        delay, since = 0.5, None
        while True:
            try:
                result = await loop.run_in_executor(self._db_thread, functools.partial(fn, *args))
            except DATABASE_ERRORS as exc:
                now = time.monotonic()
                if since is not None and now - since > self._db_retry_s:
                    raise
                if since is None or now - self._db_warned > 30.0:
                    self._db_warned = now
                    log.warning("the database is unavailable (%s); retrying", error_message(exc).splitlines()[0])
                since = since or now
                await asyncio.sleep(delay)
                delay = min(2 * delay, 5.0)
                continue
            if since is not None:
                log.warning("the database is back after %.1f s", time.monotonic() - since)
            return result

    def _written(self, study_id: str) -> None:
        if self._on_write is not None:
            try:
                self._on_write(study_id)
            except Exception as exc:  # the write itself has committed; only its report failed
                log.warning("after a write of study %s: %s", study_id, error_message(exc))

    def _write(self, fn: Callable[..., T], study_id: str, /, *args: Any) -> T:
        """``fn(sessions, study_id, *args)``, then report the write (on the database thread)."""
        try:
            return fn(self._sessions, study_id, *args)
        finally:
            self._written(study_id)

    def _save_chunks(self, chunks: list[store.ChunkData]) -> set[str]:
        if self._save_chunks_with is not None:
            added: dict[str, list[tuple[int, int]]] = {}
            for c in chunks:
                added.setdefault(c.study_id, []).append((c.point_index, c.stop - c.start))
            return self._save_chunks_with(lambda: store.save_chunks(self._sessions, chunks), added)
        try:
            return store.save_chunks(self._sessions, chunks)
        finally:
            for study_id in {c.study_id for c in chunks}:
                self._written(study_id)

    async def start(self) -> None:
        """Resume every queued or running study found in the database."""
        for study_id in await self._db(store.unfinished_study_ids, self._sessions):
            log.info("resuming study %s", study_id)
            self.launch(study_id)

    def launch(self, study_id: str) -> None:
        """Start driving study ``study_id`` (no-op if it already runs)."""
        if study_id not in self._tasks:
            self._tasks[study_id] = asyncio.create_task(self._run(study_id), name=f"study-{study_id}")

    async def cancel(self, study_id: str) -> None:
        """Stop driving study ``study_id`` (its status is set by the caller)."""
        task = self._tasks.get(study_id)
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def stop(self) -> None:
        """Stop all studies; they stay active in the database and resume at the next start."""
        self._stopping = True  # running chunks are abandoned with the workers (the runner closes next)
        tasks = list(self._tasks.values())
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
        await self._writer.stop()
        await asyncio.to_thread(self._db_thread.shutdown, wait=True)

    @property
    def active(self) -> int:
        """Number of studies being driven."""
        return len(self._tasks)

    async def _run(self, study_id: str) -> None:
        try:
            await self._execute(study_id)
        except asyncio.CancelledError:
            raise
        except BaseException as exc:
            while isinstance(exc, BaseExceptionGroup) and exc.exceptions:
                exc = exc.exceptions[0]
            if isinstance(exc, asyncio.CancelledError):
                raise
            if isinstance(exc, _StoppedError):
                return
            log.warning("study %s failed: %s", study_id, error_message(exc))
            await self._db(self._write, store.fail_study, study_id, error_message(exc))
        finally:
            self._tasks.pop(study_id, None)

    async def _execute(self, study_id: str) -> None:
        study = await self._db(store.get_study, self._sessions, study_id)
        if study is None or study.status not in store.ACTIVE:
            return
        params = make_params(study.preset, study.params)
        grid = store.grid_points(study.grid)
        done_points = await self._db(store.finished_points, self._sessions, study_id)
        started = study.status == "running"
        size = study.chunk_samples
        n = int(study.samples)
        slots = self._key_slots(int(study.key_id))
        owner = f"key:{study.key_id}"
        async with asyncio.TaskGroup() as group:
            for index, (mu, sigma_mpa, patch_mm) in enumerate(grid):
                if index in done_points:
                    continue
                point = study_point(study.grid, mu, sigma_mpa, patch_mm, n, int(study.seed))
                stored = await self._db(store.chunk_ranges, self._sessions, study_id, index)
                missing = [a for a in range(0, n, size) if a not in stored]
                state = {"remaining": len(missing)}
                if not missing:
                    if not started:
                        started = await self._start(study_id)
                    group.create_task(
                        self._finish_point(
                            study_id, index, (mu, sigma_mpa, patch_mm), n, owner, (params, point), study.transient
                        )
                    )
                    continue
                for a in missing:
                    await slots.acquire()
                    if not started:
                        try:
                            started = await self._start(study_id)
                        except BaseException:
                            slots.release()
                            raise
                    b = min(n, a + size)
                    # The slot is freed exactly once: by the chunk when its task returns, or when the
                    # task ends without having run (cancelled before its first step, e.g. because
                    # another chunk of the study failed), which would otherwise leak the slot.
                    release = _Once(slots.release)
                    try:
                        task = group.create_task(
                            self._chunk(
                                study_id,
                                index,
                                (mu, sigma_mpa, patch_mm),
                                params,
                                point,
                                a,
                                b,
                                study,
                                state,
                                release,
                                owner,
                            )
                        )
                    except BaseException:
                        release()
                        raise
                    task.add_done_callback(release.on_done)

    async def _start(self, study_id: str) -> bool:
        if not await self._db(self._write, store.start_study, study_id):
            raise _StoppedError(study_id)
        return True

    async def _chunk(
        self,
        study_id: str,
        index: int,
        coords: tuple[float, float, float],
        params: Any,
        point: StudyPoint,
        a: int,
        b: int,
        study: Any,
        state: dict[str, int],
        release: Callable[[], None],
        owner: str,
    ) -> None:
        try:
            if study.transient is not None:  # spec section 15: each sample's transient too
                opts = study.transient
                fut = self.runner.submit_for(
                    owner, transient_sample_chunk, params, point, a, b, tolerance=study.tolerance,
                    max_duration_s=opts["max_duration_s"], perturbation_m=opts["perturbation_m"],
                )  # fmt: skip
            else:
                fut = self.runner.submit_for(owner, sample_chunk, params, point, a, b, tolerance=study.tolerance)
            data: bytes = await self._outcome_or_stop(fut)
        finally:
            release()
        if not await self._writer.save(store.ChunkData(study_id, index, a, b, data)):
            raise _StoppedError(study_id)
        self.samples_total += b - a
        self.rate.add(b - a)
        state["remaining"] -= 1
        if state["remaining"] == 0:
            await self._finish_point(study_id, index, coords, point.n_samples, owner, (params, point), study.transient)

    async def _outcome_or_stop(self, fut: concurrent.futures.Future[T]) -> T:
        """:func:`_outcome`; when the study is cancelled meanwhile, its task is stopped in its worker.

        A cancelled study's running chunks end within seconds (their workers are killed and
        replaced), not when they would have finished. At shutdown the runner kills every worker.
        """
        try:
            return await _outcome(fut)
        except asyncio.CancelledError:
            if not self._stopping:
                self.runner.stop(fut)
            raise

    async def _finish_point(
        self,
        study_id: str,
        index: int,
        coords: tuple[float, float, float],
        n_samples: int,
        owner: str,
        field: tuple[Any, StudyPoint] | None = None,
        transient: dict[str, float] | None = None,
    ) -> None:
        uncovered = f"grid point {index}: the stored chunks do not cover its {n_samples} samples"
        if self.runner.shares_files:
            # Pickling megabytes would hold the interpreter lock (and stall every request) for tens of ms;
            # the database thread streams the chunks into a file that the worker reads.
            fd, path = tempfile.mkstemp(prefix="squeal-point-", suffix=".chunks")
            os.close(fd)
            try:
                layout = await self._db(store.write_point_file, self._sessions, study_id, index, path)
                if sum(b - a for a, b, _ in layout) != n_samples:
                    raise RuntimeError(uncovered)
                if transient is not None:
                    fut = self.runner.submit_for(owner, summarise_transient_chunk_file, path, layout, **transient)
                else:
                    fut = self.runner.submit_for(owner, summarise_chunk_file, path, layout)
                result = await self._outcome_or_stop(fut)
            finally:
                with contextlib.suppress(OSError):
                    os.unlink(path)
        else:
            chunks = await self._db(store.load_chunks, self._sessions, study_id, index)
            if sum(c.stop - c.start for c in chunks) != n_samples:
                raise RuntimeError(uncovered)
            encoded = [(c.start, c.stop, c.data) for c in chunks]
            del chunks
            if transient is not None:
                fut = self.runner.submit_for(owner, summarise_transient_chunks, encoded, **transient)
            else:
                fut = self.runner.submit_for(owner, summarise_chunks, encoded)
            result = await self._outcome_or_stop(fut)
        if field is not None and field[1].field_tolerance:  # the point names its tolerance and bound (spec 11)
            params, point = field
            bound = await self._outcome_or_stop(self.runner.submit_for(owner, point.covariance_error_bound, params))
            result = {**result, "field_tolerance": point.field_tolerance, "covariance_error_bound": bound}
        stored = await self._db(self._write, store.finish_point, study_id, index, coords, result)
        if not stored:
            raise _StoppedError(study_id)
