"""Uncertainty-propagation jobs (``POST /v1/uq``): their rows, their worker task and their driver.

A job is one :func:`squeal_model.uq.run_uq` call, run as a single task on the service's runner
(the studies' :class:`.pool.WorkerPool`, in the submitting key's lane, so keys share the workers
with their studies), never in the API process. The row holds the request and, once the task
returns, the result (``UQResult.to_dict``, no per-run data); the per-run CSV is stored as blocks
of at most :data:`RUN_BLOCK_ROWS` rows (:class:`UQRunBlock`): the task writes them to a file (on a
runner on this host; a runner elsewhere returns them) that the driver copies to the database a few
blocks at a time, and ``result.csv`` streams them back the same way, so the API process never
holds all runs of a job (ten million runs are about a gigabyte of CSV). A job found queued or running
at start runs again from the beginning (its task had died with the previous process; run_uq is
deterministic in its seed, so the result is the same). Progress: on a runner on this host the
task writes its ``(done, total)`` model runs to a file that the driver reads every half second
and stores; elsewhere (Dask) the progress jumps from 0 to the total at the end.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import csv
import hashlib
import io
import json
import logging
import math
import os
import tempfile
import uuid
import zlib
from collections.abc import AsyncIterator, Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import defer

from squeal_model.uq import SUBSET_REPLICATES, UQModel, UQResult, run_uq

from ..errors import DATABASE_ERRORS
from ..models import ApiKey, utcnow
from ..uq_models import RUN_BLOCK_ROWS, UQJob, UQRunBlock
from . import store
from .manager import error_message
from .runners import Runner

__all__ = [
    "UQDriver",
    "UQRequest",
    "cancel_job",
    "cancel_key_jobs",
    "count_by_status",
    "create_job",
    "get_job",
    "list_jobs",
    "model_evaluations",
    "prune_jobs",
    "read_blocks",
    "read_runs",
    "run_blocks",
    "store_runs",
    "stream_runs",
    "uq_task",
    "write_blocks",
]

log = logging.getLogger("squeal.service.uq")


@dataclass(frozen=True, slots=True)
class UQRequest:
    """A validated request: what to store."""

    spec: dict[str, Any]
    method: str
    samples: int
    seed: int
    evaluations: int


def model_evaluations(model: UQModel, method: str, samples: int) -> int:
    """Model runs of ``method`` with ``samples`` (as :func:`squeal_model.uq.run_uq` counts them).

    ``mc`` and ``pce``: ``N``; ``qmc``: ``R * 2**m`` scrambled points (at most ``N``); ``sobol``:
    ``N (d + 2)``, plus ``N`` with a random field (its own group); ``subset``: its budget,
    ``10 replicates x 6 levels x N`` (the most it may run).
    """
    d = len(model.names)
    if method == "sobol":
        return samples * (d + 2 + (1 if model.random_field else 0))
    if method == "qmc":
        m = max(0, math.floor(math.log2(max(samples / 8, 1))))
        return int(max(2, samples // 2**m) * 2**m)
    if method == "subset":
        return SUBSET_REPLICATES * 6 * samples
    return samples


def request_hash(req: UQRequest) -> str:
    """SHA-256 of a validated request (for ``Idempotency-Key``).

    Its JSON as validated (the spec's keys in the core's order) with the inputs in the order
    given: that order is the order of the draws, so two orders are two requests.
    """
    body = {"spec": req.spec, "method": req.method, "samples": req.samples, "seed": req.seed}
    canonical = json.dumps(body, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()


# -- the worker task --------------------------------------------------------------------------


def _finite(value: Any) -> Any:
    """``value`` with every non-finite float as ``None`` (JSON has no NaN)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _write_progress(path: str, done: int, total: int) -> None:
    tmp = f"{path}.tmp"
    with open(tmp, "w", encoding="ascii") as f:
        f.write(f"{done} {total}")
    os.replace(tmp, path)


def run_blocks(result: UQResult) -> Iterator[bytes]:
    """The model runs of ``result`` as CSV, zlib-compressed, :data:`RUN_BLOCK_ROWS` rows a block.

    Block 0 starts with the header (``run``, the uncertain inputs, the quantity); a method that
    keeps no runs has no blocks. Only one block's rows exist as text at a time.
    """
    if result.X is None or result.Y is None:
        return
    n = len(result.Y)
    for start in range(0, max(n, 1), RUN_BLOCK_ROWS):
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        if start == 0:
            writer.writerow(["run", *result.inputs, result.quantity])
        stop = min(start + RUN_BLOCK_ROWS, n)
        xs, ys = result.X[start:stop].tolist(), result.Y[start:stop].tolist()
        for i, (x, y) in enumerate(zip(xs, ys, strict=True), start):
            writer.writerow([i, *(repr(float(v)) for v in x), repr(float(y))])
        yield zlib.compress(buf.getvalue().encode("utf-8"), 6)


def write_blocks(path: str, blocks: Iterable[bytes]) -> int:
    """Write ``blocks`` to the file ``path``, each after its length (8 bytes, big-endian); return how many."""
    count = 0
    with open(path, "wb") as f:
        for data in blocks:
            f.write(len(data).to_bytes(8, "big"))
            f.write(data)
            count += 1
    return count


def read_blocks(path: str) -> Iterator[bytes]:
    """The blocks of a file of :func:`write_blocks`, one at a time."""
    with open(path, "rb") as f:
        while head := f.read(8):
            size = int.from_bytes(head, "big")
            data = f.read(size)
            if len(head) != 8 or len(data) != size:
                raise OSError(f"the runs file {path} is truncated")
            yield data


def uq_task(
    spec: dict[str, Any],
    method: str,
    samples: int,
    seed: int,
    progress_path: str | None = None,
    stop_path: str | None = None,
    runs_path: str | None = None,
) -> tuple[bytes, list[bytes] | None]:
    """Run the propagation; return the JSON of ``{"result": to_dict(), "run_blocks": n or null}`` and the blocks.

    ``progress_path``: a file the task writes ``done total`` to; ``stop_path``: a file whose
    removal stops the task between batches (a cancelled job on a runner that cannot kill it);
    ``runs_path``: a file the task writes the blocks of its runs to (:func:`write_blocks`; on a
    runner on this host), else they are returned (a runner elsewhere, Dask).

    The runs (:func:`run_blocks`: one CSV row per model run, ``run``, the uncertain inputs, the
    quantity) exist when the method keeps them (``mc``, ``qmc``, ``sobol``: the Saltelli design,
    ``pce``); ``run_blocks`` is then their number of blocks, else ``null``.
    """

    def progress(done: int, total: int) -> None:
        if progress_path is not None:
            with contextlib.suppress(OSError):
                _write_progress(progress_path, done, total)

    def cancelled() -> bool:
        return stop_path is not None and not os.path.exists(stop_path)

    result = run_uq(spec, method=method, samples=samples, seed=seed, threads=1, progress=progress, cancelled=cancelled)
    kept = result.X is not None and result.Y is not None
    blocks: list[bytes] | None = None
    count: int | None = None
    if kept and runs_path is not None:
        count = write_blocks(runs_path, run_blocks(result))
    elif kept:
        blocks = list(run_blocks(result))
        count = len(blocks)
    head = {"result": _finite(result.to_dict()), "run_blocks": count}
    return json.dumps(head, allow_nan=False).encode("utf-8"), blocks


def _read_progress(path: str) -> tuple[int, int] | None:
    try:
        with open(path, encoding="ascii") as f:
            done, total = f.read().split()
        return int(done), int(total)
    except (OSError, ValueError):
        return None


# -- rows -------------------------------------------------------------------------------------


def create_job(
    sessions: store.Sessions,
    key_id: int,
    req: UQRequest,
    *,
    request_hash: str,
    idempotency_key: str | None,
    max_active: int,
) -> tuple[UQJob, bool]:
    """Store a queued job (as :func:`.store.create_study`: the same idempotency and per-key quota)."""
    with sessions.begin() as s:
        locked = s.execute(
            update(ApiKey).where(ApiKey.id == key_id, ApiKey.revoked_at.is_(None)).values(prefix=ApiKey.prefix)
        )
        if locked.rowcount != 1:  # type: ignore[attr-defined]
            raise store.KeyRevokedError(f"API key {key_id} was revoked")
        if idempotency_key is not None:
            old = s.scalar(select(UQJob).where(UQJob.key_id == key_id, UQJob.idempotency_key == idempotency_key))
            if old is not None:
                if old.request_hash != request_hash:
                    raise store.IdempotencyConflictError(
                        f"Idempotency-Key {idempotency_key!r} was used with another request body"
                    )
                s.expunge(old)
                return old, False
        active = s.scalar(
            select(func.count()).select_from(UQJob).where(UQJob.key_id == key_id, UQJob.status.in_(store.ACTIVE))
        )
        if (active or 0) >= max_active:
            raise store.StudyLimitError(
                f"this key already has {active} unfinished uncertainty jobs (limit {max_active}, "
                "SQUEAL_MAX_RUNNING_PER_KEY); wait for one to finish or cancel one"
            )
        job = UQJob(
            id=uuid.uuid4().hex,
            key_id=key_id,
            status="queued",
            method=req.method,
            samples=req.samples,
            seed=req.seed,
            spec=req.spec,
            evaluations=req.evaluations,
            done_evaluations=0,
            idempotency_key=idempotency_key,
            request_hash=request_hash,
            created_at=utcnow(),
        )
        s.add(job)
        s.flush()
        s.expunge(job)
    return job, True


#: The column a status needs not: the result (the runs are rows of their own, :class:`UQRunBlock`).
_HEAVY = (defer(UQJob.result),)


def get_job(sessions: store.Sessions, job_id: str, *, with_result: bool = False) -> UQJob | None:
    """The job ``job_id`` (detached), or ``None``; its ``result`` only ``with_result``."""
    with sessions() as s:
        q = select(UQJob).where(UQJob.id == job_id)
        job = s.scalar(q if with_result else q.options(*_HEAVY))
        if job is not None:
            s.expunge(job)
        return job


#: Blocks of runs written in one transaction (each at most :data:`RUN_BLOCK_ROWS` runs, ~0.3 MB compressed).
_BLOCKS_PER_WRITE = 8


def store_runs(sessions: store.Sessions, job_id: str, blocks: Iterable[bytes]) -> int:
    """Store the blocks of a job's runs, a few per transaction (never all of them in memory); return how many."""
    count = 0
    batch: list[bytes] = []

    def flush() -> None:
        with sessions.begin() as s:
            s.add_all(UQRunBlock(job_id=job_id, block=count - len(batch) + i, data=d) for i, d in enumerate(batch))
        batch.clear()

    for data in blocks:
        batch.append(data)
        count += 1
        if len(batch) >= _BLOCKS_PER_WRITE:
            flush()
    if batch:
        flush()
    return count


def read_runs(sessions: store.Sessions, job_id: str, start: int, count: int) -> list[bytes]:
    """Blocks ``start`` to ``start + count - 1`` of a job's runs (compressed), in order."""
    with sessions() as s:
        q = (
            select(UQRunBlock.data)
            .where(UQRunBlock.job_id == job_id, UQRunBlock.block >= start, UQRunBlock.block < start + count)
            .order_by(UQRunBlock.block)
        )
        return [bytes(d) for d in s.scalars(q)]


async def stream_runs(sessions: store.Sessions, job_id: str, blocks: int) -> AsyncIterator[bytes]:
    """The CSV of a job's ``blocks`` blocks of runs, block by block (a few read from the database at a time)."""
    for start in range(0, blocks, _BLOCKS_PER_WRITE):
        for data in await asyncio.to_thread(read_runs, sessions, job_id, start, _BLOCKS_PER_WRITE):
            yield zlib.decompress(data)


def _drop_runs(s: Any, job_ids: Any) -> None:
    s.execute(delete(UQRunBlock).where(UQRunBlock.job_id.in_(job_ids)))


def list_jobs(
    sessions: store.Sessions, key_id: int, *, limit: int, before_seq: int | None, status: str | None
) -> tuple[list[UQJob], int | None]:
    """The key's jobs, newest first; a page and the cursor of the next page (or ``None``), as studies'."""
    with sessions() as s:
        q = select(UQJob).where(UQJob.key_id == key_id).options(*_HEAVY)
        if status is not None:
            q = q.where(UQJob.status == status)
        if before_seq is not None:
            q = q.where(UQJob.seq < before_seq)
        rows = list(s.scalars(q.order_by(UQJob.seq.desc()).limit(limit + 1)))
        for row in rows:
            s.expunge(row)
    if len(rows) > limit:
        return rows[:limit], rows[limit - 1].seq
    return rows, None


def cancel_job(sessions: store.Sessions, job_id: str, key_id: int) -> UQJob | None:
    """Mark a queued or running job cancelled; return it (``None`` if not the key's)."""
    with sessions.begin() as s:
        s.execute(
            update(UQJob)
            .where(UQJob.id == job_id, UQJob.key_id == key_id, UQJob.status.in_(store.ACTIVE))
            .values(status="cancelled", finished_at=utcnow())
        )
    job = get_job(sessions, job_id)
    return job if job is not None and job.key_id == key_id else None


def cancel_key_jobs(sessions: store.Sessions, key_id: int) -> list[str]:
    """Cancel every queued or running job of key ``key_id``; return their ids.

    A running server sees it at its next poll of each job and stops its task in its worker.
    """
    with sessions.begin() as s:
        ids = list(s.scalars(select(UQJob.id).where(UQJob.key_id == key_id, UQJob.status.in_(store.ACTIVE))))
        if ids:
            s.execute(
                update(UQJob)
                .where(UQJob.id.in_(ids), UQJob.status.in_(store.ACTIVE))
                .values(status="cancelled", finished_at=utcnow())
            )
    return ids


def prune_jobs(sessions: store.Sessions, before: datetime, statuses: Sequence[str]) -> int:
    """Delete the jobs in ``statuses`` (finished ones only) that finished before ``before``, results and all.

    Returns how many jobs were deleted.
    """
    bad = set(statuses) - set(store.TERMINAL)
    if bad:
        raise ValueError(f"only finished jobs can be pruned ({', '.join(store.TERMINAL)}), not {sorted(bad)}")
    with sessions.begin() as s:
        old = select(UQJob.id).where(UQJob.status.in_(list(statuses)), UQJob.finished_at < before)
        _drop_runs(s, old.scalar_subquery())
        done = s.execute(delete(UQJob).where(UQJob.status.in_(list(statuses)), UQJob.finished_at < before))
        return int(done.rowcount)  # type: ignore[attr-defined]


def count_by_status(sessions: store.Sessions) -> dict[str, int]:
    """Number of jobs per status (all keys)."""
    with sessions() as s:
        rows = s.execute(select(UQJob.status, func.count()).group_by(UQJob.status)).all()
    return {status: int(n) for status, n in rows}


def _unfinished(sessions: store.Sessions) -> list[str]:
    with sessions() as s:
        return list(s.scalars(select(UQJob.id).where(UQJob.status.in_(store.ACTIVE)).order_by(UQJob.seq)))


def _start(sessions: store.Sessions, job_id: str) -> bool:
    """Mark the job running; drop the runs a previous attempt stored before it died."""
    with sessions.begin() as s:
        done = s.execute(
            update(UQJob)
            .where(UQJob.id == job_id, UQJob.status.in_(store.ACTIVE))
            .values(status="running", started_at=utcnow(), done_evaluations=0, run_blocks=None)
        )
        if done.rowcount:  # type: ignore[attr-defined]
            _drop_runs(s, [job_id])
        return bool(done.rowcount)  # type: ignore[attr-defined]


def _progress(sessions: store.Sessions, job_id: str, done: int | None) -> bool:
    """Store the progress ``done`` (when given); whether the job is still running (not cancelled meanwhile)."""
    with sessions.begin() as s:
        if done is None:
            return s.scalar(select(UQJob.status).where(UQJob.id == job_id)) == "running"
        wrote = s.execute(
            update(UQJob).where(UQJob.id == job_id, UQJob.status == "running").values(done_evaluations=done)
        )
        return bool(wrote.rowcount)  # type: ignore[attr-defined]


def _finish(sessions: store.Sessions, job_id: str, head: bytes, stored: int | None) -> None:
    """Mark the job succeeded with its result and ``stored`` blocks of runs (dropped if it ended meanwhile)."""
    data = json.loads(head)
    result = data["result"]
    with sessions.begin() as s:
        done = s.execute(
            update(UQJob)
            .where(UQJob.id == job_id, UQJob.status == "running")
            .values(
                status="succeeded",
                result=result,
                run_blocks=stored,
                done_evaluations=int(result["model_evaluations"]),
                evaluations=int(result["model_evaluations"]),
                finished_at=utcnow(),
            )
        )
        if not done.rowcount:  # type: ignore[attr-defined]
            _drop_runs(s, [job_id])


def _fail(sessions: store.Sessions, job_id: str, message: str) -> None:
    """Mark the job failed; drop the runs it may have stored before it failed."""
    with sessions.begin() as s:
        done = s.execute(
            update(UQJob)
            .where(UQJob.id == job_id, UQJob.status.in_(store.ACTIVE))
            .values(status="failed", error=message, finished_at=utcnow())
        )
        if done.rowcount:  # type: ignore[attr-defined]
            _drop_runs(s, [job_id])


# -- the driver -------------------------------------------------------------------------------


class _EndedElsewhereError(Exception):
    """The job is no longer running in the database (cancelled by another process)."""


class UQDriver:
    """Run the service's uncertainty jobs on ``runner``, one task each, in the key's lane."""

    def __init__(self, sessions: store.Sessions, runner: Runner, poll_s: float = 0.5) -> None:
        self._sessions = sessions
        self.runner = runner
        self._poll_s = poll_s
        self._tasks: dict[str, asyncio.Task[None]] = {}
        self._stopping = False

    async def _db(self, fn: Callable[..., Any], /, *args: Any) -> Any:
        return await asyncio.to_thread(fn, self._sessions, *args)

    async def start(self) -> None:
        """Run again every job found queued or running (its task died with the previous process)."""
        for job_id in await self._db(_unfinished):
            log.info("running uncertainty job %s again", job_id)
            self.launch(job_id)

    def launch(self, job_id: str) -> None:
        """Start driving job ``job_id`` (no-op if it already runs)."""
        if job_id not in self._tasks:
            self._tasks[job_id] = asyncio.create_task(self._run(job_id), name=f"uq-{job_id}")

    async def cancel(self, job_id: str) -> None:
        """Stop driving ``job_id`` and stop its task in its worker (its status is set by the caller)."""
        task = self._tasks.get(job_id)
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await task

    async def stop(self) -> None:
        """Stop every job; they stay unfinished in the database and run again at the next start."""
        self._stopping = True
        tasks = list(self._tasks.values())
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)

    async def _run(self, job_id: str) -> None:
        try:
            await self._execute(job_id)
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            log.warning("uncertainty job %s failed: %s", job_id, error_message(exc))
            await self._db(_fail, job_id, error_message(exc))
        finally:
            self._tasks.pop(job_id, None)

    async def _execute(self, job_id: str) -> None:
        job = await self._db(get_job, job_id)
        if job is None or job.status not in store.ACTIVE:
            return
        if not await self._db(_start, job_id):
            return
        path = stop = runs = None
        if self.runner.same_host:  # the task sees this host's files: progress, stop token and runs go through them
            fd, path = tempfile.mkstemp(prefix="squeal-uq-", suffix=".progress")
            os.close(fd)
            fd, stop = tempfile.mkstemp(prefix="squeal-uq-", suffix=".run")
            os.close(fd)
            fd, runs = tempfile.mkstemp(prefix="squeal-uq-", suffix=".runs")
            os.close(fd)
        try:
            fut = self.runner.submit_for(
                f"key:{job.key_id}", uq_task, job.spec, job.method, int(job.samples), int(job.seed), path, stop, runs
            )
            head, blocks = await self._follow(job_id, fut, path)
            count = json.loads(head)["run_blocks"]
            stored: int | None = None
            if count is not None:  # stored a few blocks at a time: the API process never holds all runs
                source = blocks if blocks is not None else read_blocks(runs) if runs is not None else []
                stored = await self._db(store_runs, job_id, source)
                if stored != count:
                    raise OSError(f"the task wrote {count} blocks of runs, {stored} were read back")
            await self._db(_finish, job_id, head, stored)
        except _EndedElsewhereError:
            log.info("uncertainty job %s was cancelled meanwhile; its task is stopped", job_id)
            return
        finally:
            for p in (path, stop, runs, None if path is None else f"{path}.tmp"):
                if p is not None:
                    with contextlib.suppress(OSError):
                        os.unlink(p)

    async def _follow(
        self, job_id: str, fut: concurrent.futures.Future[tuple[bytes, list[bytes] | None]], path: str | None
    ) -> tuple[bytes, list[bytes] | None]:
        """Wait for the task, storing its progress; stop it in its worker when cancelled (not at shutdown).

        A job cancelled in the database by another process (``squeal-service studies cancel --key``)
        is seen at the next poll: its task is stopped and :class:`_EndedElsewhereError` raised.
        """
        wrapped = asyncio.wrap_future(fut)
        last = 0
        try:
            while True:
                done, _ = await asyncio.wait({wrapped}, timeout=self._poll_s)
                if done:
                    return wrapped.result()
                seen = _read_progress(path) if path is not None else None
                fresh = seen[0] if seen is not None and seen[0] != last else None
                try:
                    running = await self._db(_progress, job_id, fresh)
                except DATABASE_ERRORS as exc:  # the database is away a moment: the task goes on; ask again
                    log.debug("cannot poll uncertainty job %s: %s", job_id, exc)
                    continue
                if not running:
                    self.runner.stop(fut)
                    raise _EndedElsewhereError(job_id)
                if fresh is not None:
                    last = fresh
        except asyncio.CancelledError:
            if not self._stopping:
                self.runner.stop(fut)
            raise
