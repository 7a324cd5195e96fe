"""The job manager: drives studies on a runner and records every finished chunk and point.

Each active study has one asyncio task. It walks the grid points in order and
the chunks of ``chunk_samples`` samples of each point, submitting
``squeal_model.sample_range`` tasks to the runner while a shared pool of slots
(twice the runner's parallelism) has room. Every finished chunk is stored with
its per-sample data, so a restart (even after ``kill -9``) recomputes only the
chunks that had not finished; when all chunks of a point are stored the point
is summarised with ``squeal_model.summarise`` on the runner and stored, and its
chunks are dropped. Database calls run in worker threads, samples on the runner:
nothing CPU-bound runs on the event loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections import deque
from typing import Any

from squeal_model import SquealError, StudyPoint, make_params, sample_range, summarise
from squeal_model.montecarlo import SampleBatch

from . import store
from .runners import Runner

__all__ = ["JobManager", "error_message"]

log = logging.getLogger("squeal.service.jobs")


class _StoppedError(Exception):
    """The study is no longer running (cancelled meanwhile); stop quietly."""


def error_message(exc: BaseException) -> str:
    """A one-line message for a failed study."""
    if isinstance(exc, SquealError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


class _Rate:
    """Samples per second over a sliding window."""

    def __init__(self, window_s: float = 10.0) -> None:
        self._window = window_s
        self._events: deque[tuple[float, int]] = deque()

    def add(self, n: int) -> None:
        self._events.append((time.monotonic(), n))

    def per_second(self) -> float:
        now = time.monotonic()
        while self._events and self._events[0][0] < now - self._window:
            self._events.popleft()
        return sum(n for _, n in self._events) / self._window


class JobManager:
    """Run the service's studies on ``runner``, recording progress through :mod:`.store`.

    Parameters
    ----------
    sessions
        Session factory of the service database.
    runner
        Where the sample tasks run.
    parallelism
        Tasks the runner executes at once; twice as many are kept in flight.
    """

    def __init__(self, sessions: store.Sessions, runner: Runner, *, parallelism: int) -> None:
        self._sessions = sessions
        self.runner = runner
        self._slots = asyncio.Semaphore(max(1, 2 * parallelism))
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self.samples_total = 0
        self.rate = _Rate()

    async def start(self) -> None:
        """Resume every queued or running study found in the database."""
        for study_id in await asyncio.to_thread(store.unfinished_study_ids, self._sessions):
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
        tasks = list(self._tasks.values())
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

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
            await asyncio.to_thread(store.fail_study, self._sessions, study_id, error_message(exc))
        finally:
            self._tasks.pop(study_id, None)

    async def _execute(self, study_id: str) -> None:
        study = await asyncio.to_thread(store.get_study, self._sessions, study_id)
        if study is None or study.status not in store.ACTIVE:
            return
        params = make_params(study.preset, study.params)
        grid = store.grid_points(study.grid)
        done_points = await asyncio.to_thread(store.finished_points, self._sessions, study_id)
        started = study.status == "running"
        size = study.chunk_samples
        n = int(study.samples)
        async with asyncio.TaskGroup() as group:
            for index, (mu, sigma_mpa, patch_mm) in enumerate(grid):
                if index in done_points:
                    continue
                point = StudyPoint(
                    mu=mu, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=n, seed=int(study.seed)
                )
                stored = await asyncio.to_thread(store.chunk_ranges, self._sessions, study_id, index)
                missing = [a for a in range(0, n, size) if a not in stored]
                state = {"remaining": len(missing)}
                if not missing:
                    if not started:
                        started = await self._start(study_id)
                    group.create_task(self._finish_point(study_id, index, (mu, sigma_mpa, patch_mm), n))
                    continue
                for a in missing:
                    await self._slots.acquire()
                    if not started:
                        try:
                            started = await self._start(study_id)
                        except BaseException:
                            self._slots.release()
                            raise
                    b = min(n, a + size)
                    group.create_task(
                        self._chunk(study_id, index, (mu, sigma_mpa, patch_mm), params, point, a, b, study, state)
                    )

    async def _start(self, study_id: str) -> bool:
        if not await asyncio.to_thread(store.start_study, self._sessions, study_id):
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
    ) -> None:
        try:
            fut = self.runner.submit(sample_range, params, point, a, b, tolerance=study.tolerance)
            batch: SampleBatch = await asyncio.wrap_future(fut)
        finally:
            self._slots.release()
        if not await asyncio.to_thread(store.save_chunk, self._sessions, study_id, index, batch):
            raise _StoppedError(study_id)
        self.samples_total += b - a
        self.rate.add(b - a)
        state["remaining"] -= 1
        if state["remaining"] == 0:
            await self._finish_point(study_id, index, coords, point.n_samples)

    async def _finish_point(
        self, study_id: str, index: int, coords: tuple[float, float, float], n_samples: int
    ) -> None:
        batches = await asyncio.to_thread(store.load_chunks, self._sessions, study_id, index)
        if sum(b.stop - b.start for b in batches) != n_samples:
            raise RuntimeError(f"grid point {index}: the stored chunks do not cover its {n_samples} samples")
        result = await asyncio.wrap_future(self.runner.submit(summarise, batches))
        stored = await asyncio.to_thread(store.finish_point, self._sessions, study_id, index, coords, result.to_dict())
        if not stored:
            raise _StoppedError(study_id)
