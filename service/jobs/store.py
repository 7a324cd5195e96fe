"""The study store: every database read and write of keys, studies, points and chunks.

Functions are synchronous (call them from a worker thread, never on the event
loop) and each runs in its own transaction.
"""

from __future__ import annotations

import hashlib
import itertools
import secrets
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from datetime import datetime
from typing import Any, cast

from sqlalchemy import CursorResult, Table, bindparam, delete, func, insert, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from ..models import ApiKey, PointResult, SampleChunk, Study, utcnow

__all__ = [
    "ACTIVE",
    "TERMINAL",
    "ChunkData",
    "IdempotencyConflictError",
    "KeyRevokedError",
    "StudyLimitError",
    "StudyRecord",
    "StudySpec",
    "cancel_key_studies",
    "cancel_study",
    "chunk_ranges",
    "count_by_status",
    "create_key",
    "create_study",
    "fail_study",
    "find_key",
    "finish_point",
    "finished_points",
    "get_study",
    "grid_points",
    "grid_sizes",
    "key_is_valid",
    "list_keys",
    "list_studies",
    "load_chunks",
    "partial_samples",
    "point_results",
    "prune_studies",
    "read_study",
    "revoke_key",
    "save_chunks",
    "start_study",
    "unfinished_study_ids",
]

ACTIVE = ("queued", "running")
TERMINAL = ("succeeded", "failed", "cancelled")
Sessions = sessionmaker[Session]

# Hot paths (status reads, chunk writes) use Core statements on the tables: no ORM unit of work,
# no identity map, no session synchronisation of bulk updates.
_studies = cast(Table, Study.__table__)
_chunks = cast(Table, SampleChunk.__table__)


class IdempotencyConflictError(Exception):
    """An ``Idempotency-Key`` was used before with another request body."""


class KeyRevokedError(Exception):
    """The API key was revoked or deleted meanwhile."""


class StudyLimitError(Exception):
    """The key already has as many unfinished studies as allowed."""


@dataclass(frozen=True, slots=True)
class StudySpec:
    """A validated study request, ready to store."""

    preset: str
    params: dict[str, Any]
    grid: dict[str, Any]
    samples: int
    seed: int
    tolerance: float
    chunk_samples: int
    #: a transient study's options (max_duration_s, audible_velocity_m_per_s, perturbation_m), or None
    transient: dict[str, Any] | None = None


@dataclass(frozen=True, slots=True)
class StudyRecord:
    """An immutable snapshot of a study row: what its status, ownership and result checks need."""

    id: str
    key_id: int
    status: str
    preset: str
    params: dict[str, Any]
    grid: dict[str, Any]
    samples: int
    seed: int
    tolerance: float
    points_total: int
    points_done: int
    total_samples: int
    done_samples: int
    error: str | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    #: a transient study's options (spec section 15), None for a modal study
    transient: dict[str, Any] | None = None
    #: ``(point index, samples stored)`` of the grid points begun and not finished, in grid order
    partial: tuple[tuple[int, int], ...] = ()


_RECORD_COLUMNS = [f.name for f in fields(StudyRecord) if f.name != "partial"]
_READ_STUDY = select(*(_studies.c[name] for name in _RECORD_COLUMNS)).where(_studies.c.id == bindparam("study_id"))
_PARTIAL = (
    select(_chunks.c.point_index, func.sum(_chunks.c.stop - _chunks.c.start))
    .where(_chunks.c.study_id == bindparam("study_id"))
    .group_by(_chunks.c.point_index)
    .order_by(_chunks.c.point_index)
)


@dataclass(frozen=True, slots=True)
class ChunkData:
    """A finished chunk of a grid point: samples ``start <= i < stop`` encoded by :mod:`.tasks`."""

    study_id: str
    point_index: int
    start: int
    stop: int
    data: bytes


def grid_sizes(grid: Mapping[str, Any]) -> Sequence[float]:
    """The grid's third coordinate: patch edges, or correlation lengths of correlated fields (mm)."""
    sizes: Sequence[float] = grid["patch_mm"] if "patch_mm" in grid else grid["correlation_mm"]
    return sizes


def grid_points(grid: Mapping[str, Any]) -> list[tuple[float, float, float]]:
    """Grid points ``(mu, sigma_mpa, size_mm)`` in storage order (mu slowest, size fastest).

    ``size_mm`` is the patch edge, or the correlation length of a correlated grid (the
    ``point_results.patch_mm`` column holds it; the API names it by the grid's kind).
    """
    return list(itertools.product(grid["mu"], grid["sigma_mpa"], grid_sizes(grid)))


def _hash_key(key: str) -> str:
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


# -- keys ------------------------------------------------------------------------------------


def create_key(sessions: Sessions, name: str) -> tuple[ApiKey, str]:
    """Create an API key named ``name``; return the row and the key (shown once, stored hashed)."""
    key = "sq_" + secrets.token_urlsafe(32)
    row = ApiKey(name=name, prefix=key[:10], key_hash=_hash_key(key), created_at=utcnow())
    with sessions.begin() as s:
        s.add(row)
    return row, key


def find_key(sessions: Sessions, key: str) -> ApiKey | None:
    """The valid (not revoked) key row whose hash matches ``key``, or ``None``."""
    with sessions() as s:
        return s.scalars(select(ApiKey).where(ApiKey.key_hash == _hash_key(key), ApiKey.revoked_at.is_(None))).first()


def key_is_valid(sessions: Sessions, key_id: int) -> bool:
    """Whether the key ``key_id`` exists and is not revoked."""
    with sessions() as s:
        return s.scalar(select(ApiKey.id).where(ApiKey.id == key_id, ApiKey.revoked_at.is_(None))) is not None


def revoke_key(sessions: Sessions, key_id: int) -> ApiKey | None:
    """Mark the key ``key_id`` revoked (kept once revoked); return it, or ``None`` if there is none."""
    with sessions.begin() as s:
        s.execute(update(ApiKey).where(ApiKey.id == key_id, ApiKey.revoked_at.is_(None)).values(revoked_at=utcnow()))
        return s.get(ApiKey, key_id)


def list_keys(sessions: Sessions) -> list[ApiKey]:
    """All keys, oldest first."""
    with sessions() as s:
        return list(s.scalars(select(ApiKey).order_by(ApiKey.id)))


# -- studies ---------------------------------------------------------------------------------


def create_study(
    sessions: Sessions,
    key_id: int,
    spec: StudySpec,
    *,
    request_hash: str,
    idempotency_key: str | None,
    max_active: int,
) -> tuple[Study, bool]:
    """Store a new queued study; return it and whether it was created.

    With an ``idempotency_key`` already used by this key the earlier study is
    returned (``created`` false) when ``request_hash`` matches.

    Raises
    ------
    IdempotencyConflictError
        The idempotency key was used with another body.
    StudyLimitError
        The key already has ``max_active`` queued or running studies.
    KeyRevokedError
        The key was revoked or deleted.
    """
    with sessions.begin() as s:
        # Lock the key's row first, so that the count below and the insert are one step for this key
        # on every database: a row lock on PostgreSQL, the database's write lock on SQLite (taken by
        # this first write, before anything is read).
        locked = s.execute(
            update(ApiKey).where(ApiKey.id == key_id, ApiKey.revoked_at.is_(None)).values(prefix=ApiKey.prefix)
        )
        if locked.rowcount != 1:  # type: ignore[attr-defined]
            raise KeyRevokedError(f"API key {key_id} was revoked")
        if idempotency_key is not None:
            old = _by_idempotency(s, key_id, idempotency_key)
            if old is not None:
                return _same_or_conflict(old, request_hash, idempotency_key), False
        active = s.scalar(
            select(func.count()).select_from(Study).where(Study.key_id == key_id, Study.status.in_(ACTIVE))
        )
        if (active or 0) >= max_active:
            raise StudyLimitError(
                f"this key already has {active} unfinished studies (limit {max_active}, SQUEAL_MAX_RUNNING_PER_KEY)"
                "; wait for one to finish or cancel one"
            )
        n_points = len(spec.grid["mu"]) * len(spec.grid["sigma_mpa"]) * len(grid_sizes(spec.grid))
        study = Study(
            id=uuid.uuid4().hex,
            key_id=key_id,
            status="queued",
            preset=spec.preset,
            params=spec.params,
            grid=spec.grid,
            samples=spec.samples,
            seed=spec.seed,
            tolerance=spec.tolerance,
            chunk_samples=spec.chunk_samples,
            transient=spec.transient,
            points_total=n_points,
            points_done=0,
            total_samples=n_points * spec.samples,
            done_samples=0,
            idempotency_key=idempotency_key,
            request_hash=request_hash,
            created_at=utcnow(),
        )
        s.add(study)
        try:
            s.flush()
        except IntegrityError:
            s.rollback()
            created = False
        else:
            created = True
    if created:
        return study, True
    # A concurrent request with the same idempotency key won the race.
    assert idempotency_key is not None
    with sessions() as s:
        old = _by_idempotency(s, key_id, idempotency_key)
        if old is None:
            raise RuntimeError("the study could not be stored")
        return _same_or_conflict(old, request_hash, idempotency_key), False


def _by_idempotency(s: Session, key_id: int, idempotency_key: str) -> Study | None:
    return s.scalars(select(Study).where(Study.key_id == key_id, Study.idempotency_key == idempotency_key)).first()


def _same_or_conflict(old: Study, request_hash: str, idempotency_key: str) -> Study:
    if old.request_hash != request_hash:
        raise IdempotencyConflictError(
            f"Idempotency-Key {idempotency_key!r} was already used with a different request body "
            f"(study {old.id}); use a new key for a new study"
        )
    return old


def get_study(sessions: Sessions, study_id: str, key_id: int | None = None) -> Study | None:
    """The study ``study_id`` (only if owned by ``key_id`` when given)."""
    with sessions() as s:
        q = select(Study).where(Study.id == study_id)
        if key_id is not None:
            q = q.where(Study.key_id == key_id)
        return s.scalars(q).first()


def read_study(sessions: Sessions, study_id: str) -> StudyRecord | None:
    """A snapshot of the study ``study_id`` (any owner), or ``None``; one cheap Core query."""
    engine = sessions.kw["bind"]
    with engine.connect() as conn:
        row = conn.execute(_READ_STUDY, {"study_id": study_id}).first()
        if row is None:
            return None
        partial = tuple((int(i), int(n)) for i, n in conn.execute(_PARTIAL, {"study_id": study_id}))
    return StudyRecord(**row._mapping, partial=partial)


def partial_samples(sessions: Sessions, study_ids: Sequence[str]) -> dict[str, tuple[tuple[int, int], ...]]:
    """``(point index, samples stored)`` of the begun, unfinished points of each study (stored chunks)."""
    if not study_ids:
        return {}
    with sessions() as s:
        rows = s.execute(
            select(_chunks.c.study_id, _chunks.c.point_index, func.sum(_chunks.c.stop - _chunks.c.start))
            .where(_chunks.c.study_id.in_(list(study_ids)))
            .group_by(_chunks.c.study_id, _chunks.c.point_index)
            .order_by(_chunks.c.study_id, _chunks.c.point_index)
        ).all()
    out: dict[str, list[tuple[int, int]]] = {}
    for sid, index, n in rows:
        out.setdefault(sid, []).append((int(index), int(n)))
    return {sid: tuple(v) for sid, v in out.items()}


def list_studies(
    sessions: Sessions, key_id: int, *, limit: int, before_seq: int | None, status: str | None
) -> tuple[list[Study], int | None]:
    """The key's studies, newest first; return a page and the cursor of the next page (or ``None``)."""
    with sessions() as s:
        q = select(Study).where(Study.key_id == key_id)
        if status is not None:
            q = q.where(Study.status == status)
        if before_seq is not None:
            q = q.where(Study.seq < before_seq)
        rows = list(s.scalars(q.order_by(Study.seq.desc()).limit(limit + 1)))
    if len(rows) > limit:
        return rows[:limit], rows[limit - 1].seq
    return rows, None


def cancel_study(sessions: Sessions, study_id: str, key_id: int) -> StudyRecord | None:
    """Cancel a queued or running study; return it, or ``None`` if not found.

    Finished points are kept, and so are the stored chunks of the points begun and not finished
    (:attr:`StudyRecord.partial` says how far each got; chunks that return later are not stored).
    """
    with sessions.begin() as s:
        s.execute(
            update(Study)
            .where(Study.id == study_id, Study.key_id == key_id, Study.status.in_(ACTIVE))
            .values(status="cancelled", finished_at=utcnow())
        )
    record = read_study(sessions, study_id)
    return record if record is not None and record.key_id == key_id else None


def cancel_key_studies(sessions: Sessions, key_id: int) -> list[str]:
    """Cancel every queued or running study of key ``key_id``; return their ids.

    A running server stops driving them at its next write of each (within a chunk's time).
    """
    with sessions.begin() as s:
        ids = list(s.scalars(select(Study.id).where(Study.key_id == key_id, Study.status.in_(ACTIVE))))
        if ids:
            s.execute(
                update(Study)
                .where(Study.id.in_(ids), Study.status.in_(ACTIVE))
                .values(status="cancelled", finished_at=utcnow())
            )
    return ids


def prune_studies(sessions: Sessions, before: datetime, statuses: Sequence[str]) -> int:
    """Delete the studies in ``statuses`` (finished ones only) that finished before ``before``.

    Their point results and stored chunks go with them. Returns how many studies were deleted.
    """
    bad = set(statuses) - set(TERMINAL)
    if bad:
        raise ValueError(f"only finished studies can be pruned ({', '.join(TERMINAL)}), not {sorted(bad)}")
    with sessions.begin() as s:
        ids = list(s.scalars(select(Study.id).where(Study.status.in_(list(statuses)), Study.finished_at < before)))
        for batch in _batches(ids, 500):
            s.execute(delete(SampleChunk).where(SampleChunk.study_id.in_(batch)))
            s.execute(delete(PointResult).where(PointResult.study_id.in_(batch)))
            s.execute(delete(Study).where(Study.id.in_(batch)))
    return len(ids)


def _batches(items: Sequence[str], n: int) -> list[list[str]]:
    return [list(items[i : i + n]) for i in range(0, len(items), n)]


def unfinished_study_ids(sessions: Sessions) -> list[str]:
    """Ids of queued or running studies, oldest first (resumed at start-up)."""
    with sessions() as s:
        return list(s.scalars(select(Study.id).where(Study.status.in_(ACTIVE)).order_by(Study.seq)))


def count_by_status(sessions: Sessions) -> dict[str, int]:
    """Number of studies per status (all keys)."""
    with sessions() as s:
        rows = s.execute(select(Study.status, func.count()).group_by(Study.status)).all()
    return {status: int(n) for status, n in rows}


def start_study(sessions: Sessions, study_id: str) -> bool:
    """Mark a queued study running; ``False`` when it is no longer active."""
    with sessions.begin() as s:
        s.execute(
            update(Study)
            .where(Study.id == study_id, Study.status == "queued")
            .values(status="running", started_at=utcnow())
        )
        status = s.scalar(select(Study.status).where(Study.id == study_id))
    return status == "running"


def fail_study(sessions: Sessions, study_id: str, message: str) -> None:
    """Mark an active study failed with ``message``."""
    with sessions.begin() as s:
        s.execute(
            update(Study)
            .where(Study.id == study_id, Study.status.in_(ACTIVE))
            .values(status="failed", error=message, finished_at=utcnow())
        )


# -- points and chunks -----------------------------------------------------------------------


def finished_points(sessions: Sessions, study_id: str) -> set[int]:
    """Indexes of the finished grid points."""
    with sessions() as s:
        return set(s.scalars(select(PointResult.index).where(PointResult.study_id == study_id)))


def chunk_ranges(sessions: Sessions, study_id: str, point_index: int) -> set[int]:
    """Starts of the stored chunks of an unfinished point."""
    with sessions() as s:
        return set(
            s.scalars(
                select(SampleChunk.start).where(
                    SampleChunk.study_id == study_id, SampleChunk.point_index == point_index
                )
            )
        )


def save_chunks(sessions: Sessions, chunks: Sequence[ChunkData]) -> set[str]:
    """Store finished chunks (of one or more studies) and count their samples, in one transaction.

    Returns the ids of the studies whose chunks were stored; chunks of a study that is no
    longer running are not stored.
    """
    by_study: dict[str, list[ChunkData]] = {}
    for c in chunks:
        by_study.setdefault(c.study_id, []).append(c)
    stored: set[str] = set()
    with sessions.begin() as s:
        for study_id, items in by_study.items():
            res = s.execute(
                update(_studies)
                .where(_studies.c.id == study_id, _studies.c.status == "running")
                .values(done_samples=_studies.c.done_samples + sum(c.stop - c.start for c in items))
            )
            if isinstance(res, CursorResult) and res.rowcount == 1:
                stored.add(study_id)
        rows = [
            {"study_id": c.study_id, "point_index": c.point_index, "start": c.start, "stop": c.stop, "data": c.data}
            for c in chunks
            if c.study_id in stored
        ]
        if rows:
            s.execute(insert(_chunks), rows)
    return stored


def write_point_file(sessions: Sessions, study_id: str, point_index: int, path: str) -> list[tuple[int, int, int]]:
    """Write the stored chunks of a point, in sample order, one after the other to ``path``.

    Returns their ``(start, stop, size)``: the file and layout of :func:`.tasks.write_chunk_file`
    for :func:`.tasks.summarise_chunk_file`. The rows are streamed a few at a time, so the
    service never holds a point's data (some 50 MB at a million samples) at once: loading it all
    and then writing it stalled the event loop for up to 0.3 s when the point ended.
    """
    engine = sessions.kw["bind"]
    layout: list[tuple[int, int, int]] = []
    query = (
        select(_chunks.c.start, _chunks.c.stop, _chunks.c.data)
        .where(_chunks.c.study_id == study_id, _chunks.c.point_index == point_index)
        .order_by(_chunks.c.start)
    )
    with engine.connect() as conn, open(path, "wb") as f:
        for a, b, data in conn.execution_options(yield_per=32).execute(query):
            f.write(data)
            layout.append((int(a), int(b), len(data)))
    return layout


def load_chunks(sessions: Sessions, study_id: str, point_index: int) -> list[ChunkData]:
    """The stored chunks of a point, in sample order."""
    with sessions() as s:
        rows = s.execute(
            select(_chunks.c.start, _chunks.c.stop, _chunks.c.data)
            .where(_chunks.c.study_id == study_id, _chunks.c.point_index == point_index)
            .order_by(_chunks.c.start)
        ).all()
    return [ChunkData(study_id, point_index, int(a), int(b), bytes(d)) for a, b, d in rows]


def finish_point(
    sessions: Sessions, study_id: str, point_index: int, point: tuple[float, float, float], result: dict[str, Any]
) -> bool:
    """Store a finished point, drop its chunks; the study succeeds with its last point.

    Returns ``False`` (nothing stored) when the study is no longer running.
    """
    with sessions.begin() as s:
        res = s.execute(
            update(Study)
            .where(Study.id == study_id, Study.status == "running")
            .values(points_done=Study.points_done + 1)
        )
        if res.rowcount != 1:  # type: ignore[attr-defined]
            return False
        mu, sigma_mpa, patch_mm = point
        s.add(
            PointResult(
                study_id=study_id,
                index=point_index,
                mu=mu,
                sigma_mpa=sigma_mpa,
                patch_mm=patch_mm,
                result=result,
                finished_at=utcnow(),
            )
        )
        s.execute(delete(SampleChunk).where(SampleChunk.study_id == study_id, SampleChunk.point_index == point_index))
        s.execute(
            update(Study)
            .where(Study.id == study_id, Study.points_done == Study.points_total)
            .values(status="succeeded", finished_at=utcnow())
        )
    return True


def point_results(sessions: Sessions, study_id: str) -> list[PointResult]:
    """Finished points of a study, in grid order."""
    with sessions() as s:
        return list(s.scalars(select(PointResult).where(PointResult.study_id == study_id).order_by(PointResult.index)))
