"""Routes of ``/v1/studies``: submit, inspect, follow, fetch and cancel Monte-Carlo studies."""

from __future__ import annotations

import csv
import io
from typing import Annotated, Any

from fastapi import APIRouter, Header, Path, Query, Request, Response
from fastapi.responses import StreamingResponse
from sqlalchemy import func, select
from starlette.concurrency import run_in_threadpool

from ..db import as_utc
from ..errors import ApiError
from ..figures import FIGURES, FigureCache, render_figure
from ..jobs import specs, store
from ..jobs.reads import StudyReads
from ..models import PointResult, Study
from ..schemas import (
    ErrorPublic,
    PartialPointPublic,
    Progress,
    StudiesPublic,
    StudyCreate,
    StudyPublic,
    StudyResultPublic,
)
from .deps import CurrentKey, ManagerDep, ReadsDep, SessionsDep, SettingsDep, request_key
from .queued import Cursor, StatusFilter, next_cursor, submit
from .streams import event_stream, events_responses

__all__ = ["router", "study_public"]

router = APIRouter(prefix="/v1/studies", tags=["studies"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorPublic, "description": "missing or unknown API key"},
    404: {"model": ErrorPublic, "description": "no such study for this key"},
}


def _partial_points(study: Study | store.StudyRecord, partial: tuple[tuple[int, int], ...]) -> list[PartialPointPublic]:
    if not partial:
        return []
    grid = store.grid_points(study.grid)
    correlated = "correlation_mm" in study.grid
    out = []
    for index, done in partial:
        mu, sigma_mpa, size_mm = grid[index]
        out.append(
            PartialPointPublic(
                index=index,
                mu=mu,
                sigma_mpa=sigma_mpa,
                patch_mm=None if correlated else size_mm,
                correlation_mm=size_mm if correlated else None,
                samples=Progress(done=done, total=study.samples),
            )
        )
    return out


def study_public(study: Study | store.StudyRecord, partial: tuple[tuple[int, int], ...] | None = None) -> StudyPublic:
    """The public view of a stored study (``partial``: that of a :class:`store.StudyRecord` when not given)."""
    created = as_utc(study.created_at)
    assert created is not None
    if partial is None:
        partial = study.partial if isinstance(study, store.StudyRecord) else ()
    return StudyPublic(
        id=study.id,
        status=study.status,  # type: ignore[arg-type]
        preset=study.preset,
        params=study.params,
        grid=study.grid,  # type: ignore[arg-type]
        samples=study.samples,
        seed=study.seed,
        tolerance=study.tolerance,
        progress=Progress(done=study.done_samples, total=study.total_samples),
        points=Progress(done=study.points_done, total=study.points_total),
        created_at=created,
        started_at=as_utc(study.started_at),
        finished_at=as_utc(study.finished_at),
        error=study.error,
        transient_max_ms=None if study.transient is None else study.transient["max_duration_s"] * 1e3,
        audible_velocity_m_per_s=None if study.transient is None else study.transient["audible_velocity_m_per_s"],
        partial_points=_partial_points(study, partial),
    )


async def _owned(reads: StudyReads, study_id: str, key_id: int) -> store.StudyRecord:
    study = await reads.get(study_id)
    if study is None or study.key_id != key_id:
        raise ApiError(404, f"no study {study_id!r} for this API key")
    return study


@router.post(
    "",
    status_code=202,
    response_model=StudyPublic,
    summary="Submit a study",
    responses={
        **_ERRORS,
        413: {"model": ErrorPublic, "description": "request body too large"},
        429: {"model": ErrorPublic, "description": "too many unfinished studies for this key (see Retry-After)"},
    },
)
async def create_study(
    body: StudyCreate,
    response: Response,
    key: CurrentKey,
    sessions: SessionsDep,
    settings: SettingsDep,
    manager: ManagerDep,
    reads: ReadsDep,
    idempotency_key: Annotated[str | None, Header(min_length=1, max_length=255)] = None,
) -> StudyPublic:
    """Queue a Monte-Carlo study; every grid point uses the study's seed.

    Repeating a request with the same ``Idempotency-Key`` and body returns the same study.

    The key's quota is checked first (a key at its limit gets ``429`` before any validation
    work), then the request's limits and numerics (bounded: :func:`..jobs.specs.study_spec`).
    """
    active = await run_in_threadpool(_active_studies, sessions, key.id, idempotency_key)
    if active is not None and active >= settings.max_running_per_key:
        raise ApiError(
            429,
            f"this key already has {active} unfinished studies (limit {settings.max_running_per_key}, "
            "SQUEAL_MAX_RUNNING_PER_KEY); wait for one to finish or cancel one",
            {"Retry-After": str(settings.retry_after_s)},
        )
    spec = await run_in_threadpool(specs.study_spec, body, settings)
    study, created = await submit(
        store.create_study,
        sessions,
        key.id,
        spec,
        request_hash=specs.request_hash(body),
        idempotency_key=idempotency_key,
        settings=settings,
    )
    if created:
        reads.invalidate(study.id)
        manager.launch(study.id)
    response.headers["Location"] = f"/v1/studies/{study.id}"
    return study_public(study)


def _active_studies(sessions: store.Sessions, key_id: int, idempotency_key: str | None) -> int | None:
    """Unfinished studies of a key, or ``None`` when ``idempotency_key`` names one of its studies already.

    The quick look before a study is validated; :func:`..jobs.store.create_study` counts again in
    the transaction that stores it.
    """
    with sessions() as s:
        if idempotency_key is not None:
            known = s.scalar(select(Study.id).where(Study.key_id == key_id, Study.idempotency_key == idempotency_key))
            if known is not None:
                return None
        count = s.scalar(
            select(func.count()).select_from(Study).where(Study.key_id == key_id, Study.status.in_(store.ACTIVE))
        )
        return int(count or 0)


@router.get("", response_model=StudiesPublic, summary="List your studies", responses={401: _ERRORS[401]})
async def list_studies(
    key: CurrentKey,
    sessions: SessionsDep,
    limit: Annotated[int, Query(ge=1, le=100, description="studies per page")] = 20,
    cursor: Cursor = None,
    status: Annotated[StatusFilter | None, Query(description="only studies with this status")] = None,
) -> StudiesPublic:
    """The caller's studies, newest first."""
    before = cursor

    def page() -> tuple[list[Study], int | None, dict[str, tuple[tuple[int, int], ...]]]:
        rows, nxt = store.list_studies(sessions, key.id, limit=limit, before_seq=before, status=status)
        return rows, nxt, store.partial_samples(sessions, [s.id for s in rows if s.status != "succeeded"])

    rows, nxt, partial = await run_in_threadpool(page)
    return StudiesPublic(data=[study_public(s, partial.get(s.id, ())) for s in rows], next_cursor=next_cursor(nxt))


@router.get(
    "/{study_id}",
    response_model=StudyPublic,
    summary="Status of a study",
    responses=_ERRORS,
    openapi_extra={"security": [{"HTTPBearer": []}]},
)
async def get_study(study_id: str, request: Request) -> Response:
    """Status, progress (samples and grid points) and timestamps of a study."""
    # The hottest route (every client polls it): no dependency injection, and the JSON of a
    # snapshot is rendered once for all the polls that read that snapshot.
    reads: StudyReads = request.app.state.reads
    study = await _owned(reads, study_id, (await request_key(request)).id)
    return Response(reads.rendered(study, lambda s: study_public(s).model_dump_json()), media_type="application/json")


@router.delete(
    "/{study_id}",
    response_model=StudyPublic,
    summary="Cancel a study",
    responses={**_ERRORS, 409: {"model": ErrorPublic, "description": "the study has already ended"}},
)
async def cancel_study(
    study_id: str, key: CurrentKey, sessions: SessionsDep, reads: ReadsDep, manager: ManagerDep
) -> StudyPublic:
    """Cancel a queued or running study; its finished grid points are kept.

    The answer's ``partial_points`` say how far the points that were running got (samples stored).
    """
    study = await _owned(reads, study_id, key.id)
    if study.status in ("succeeded", "failed"):
        raise ApiError(409, f"study {study_id} has already {study.status}; nothing to cancel")
    try:
        cancelled = await run_in_threadpool(store.cancel_study, sessions, study_id, key.id)
    finally:
        reads.invalidate(study_id)
    if cancelled is None:
        raise ApiError(404, f"no study {study_id!r} for this API key")
    await manager.cancel(study_id)
    return study_public(cancelled)


@router.get(
    "/{study_id}/events",
    summary="Follow a study (Server-Sent Events)",
    responses={**_ERRORS, **events_responses("StudyPublic", "study")},
    response_class=StreamingResponse,
)
async def study_events(study_id: str, request: Request, key: CurrentKey, reads: ReadsDep) -> StreamingResponse:
    """Progress as Server-Sent Events until the study ends.

    A ``progress`` event (data: the study status JSON) whenever the progress changes, then one
    ``end`` event with the final status, or a ``stopping`` event (the status then) when the server
    shuts down first: reconnect after the restart, the study resumes. A stream whose key is
    revoked meanwhile ends with a ``revoked`` event within :data:`.streams.KEY_RECHECK_S` seconds.
    """
    await _owned(reads, study_id, key.id)

    async def read() -> StudyPublic | None:
        study = await reads.get(study_id)
        return None if study is None or study.key_id != key.id else study_public(study)

    return event_stream(request, study_id, key.id, read)


async def _finished_points(sessions: store.Sessions, study: store.StudyRecord) -> list[PointResult]:
    if study.status in store.ACTIVE:
        raise ApiError(
            409,
            f"study {study.id} is {study.status} ({study.points_done} of {study.points_total} grid points done); "
            "results are available when it has ended",
        )
    return await run_in_threadpool(store.point_results, sessions, study.id)


def _field_kind(grid: dict[str, Any], size_mm: float) -> dict[str, Any]:
    """A point's field by name: patch edge, or correlation length, kernel and marginal (spec section 11)."""
    if "correlation_mm" in grid:
        return {"patch_mm": None, "correlation_mm": size_mm, "kernel": grid["kernel"], "marginal": grid["marginal"]}
    return {"patch_mm": size_mm, "correlation_mm": None, "kernel": None, "marginal": "truncnormal"}


def _point_dict(p: PointResult, grid: dict[str, Any]) -> dict[str, Any]:
    # point_results.patch_mm holds the grid's size coordinate (store.grid_points)
    return {"mu": p.mu, "sigma_mpa": p.sigma_mpa, **_field_kind(grid, p.patch_mm), **p.result}


_RESULT_ERRORS = {**_ERRORS, 409: {"model": ErrorPublic, "description": "the study has not ended yet"}}


@router.get("/{study_id}/result", response_model=StudyResultPublic, summary="Result", responses=_RESULT_ERRORS)
async def study_result(study_id: str, key: CurrentKey, sessions: SessionsDep, reads: ReadsDep) -> dict[str, Any]:
    """Every finished grid point with the ``squeal study --json`` fields (all points once succeeded).

    A cancelled or failed study returns the points that finished before it ended, and in
    ``partial_points`` how far the points that were running got.
    """
    study = await _owned(reads, study_id, key.id)
    points = await _finished_points(sessions, study)
    partial = study_public(study).partial_points
    return {"points": [_point_dict(p, study.grid) for p in points], "partial_points": partial}


_STATS = ("min", "max", "mean", "p05", "p50", "p95")


_FIELD_COLUMNS = ("correlation_mm", "kernel", "marginal")
#: Columns of a point drawn with a field_tolerance (empty when exact; spec section 11 amendment).
_TOLERANCE_COLUMNS = ("field_tolerance", "covariance_error_bound")


#: Columns of a transient study's points (spec section 15; absent from a modal study's CSV).
_TRANSIENT_COLUMNS = (
    "audible",
    "audible_fraction",
    "audible_ci95_low",
    "audible_ci95_high",
    "unstable_quiet",
    "unstable_unsaturated",
    "saturated",
)


def _transient_row(t: dict[str, Any]) -> list[Any]:
    low, high = t["audible_ci95"]
    return [
        t["audible"],
        t["audible_fraction"],
        low,
        high,
        t["unstable_quiet"],
        t["unstable_unsaturated"],
        t["saturated"],
    ]


def _csv(points: list[PointResult], grid: dict[str, Any], transient: bool = False) -> str:
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    header = ["mu", "sigma_mpa", "patch_mm", "samples", "unstable", "unstable_fraction", "ci95_low", "ci95_high"]
    header += [f"mode{m}_frequency_hz_{s}" for m in (1, 2, 3) for s in _STATS]
    writer.writerow([*header, *_FIELD_COLUMNS, *_TOLERANCE_COLUMNS, *(_TRANSIENT_COLUMNS if transient else ())])
    for p in points:
        r = p.result
        kind = _field_kind(grid, p.patch_mm)
        row: list[Any] = [p.mu, p.sigma_mpa, kind["patch_mm"], r["samples"], r["unstable"], r["unstable_fraction"]]
        row += list(r["ci95"])
        row += [mode["frequency_hz"][s] for mode in r["modes"] for s in _STATS]
        row += [kind[c] for c in _FIELD_COLUMNS]
        row += [r.get(c) for c in _TOLERANCE_COLUMNS]
        if transient:
            row += _transient_row(r["transient"])
        writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
    return buf.getvalue()


@router.get(
    "/{study_id}/result.csv",
    summary="Result as CSV",
    response_class=Response,
    responses={**_RESULT_ERRORS, 200: {"content": {"text/csv": {"schema": {"type": "string"}}}}},
)
async def study_result_csv(study_id: str, key: CurrentKey, sessions: SessionsDep, reads: ReadsDep) -> Response:
    """The result as CSV, one row per grid point."""
    study = await _owned(reads, study_id, key.id)
    points = await _finished_points(sessions, study)
    return Response(
        _csv(points, study.grid, study.transient is not None),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="study-{study.id}.csv"'},
    )


@router.get(
    "/{study_id}/figures/{name}.png",
    summary="Figures of the result",
    response_class=Response,
    responses={
        **_RESULT_ERRORS,
        429: {"model": ErrorPublic, "description": "too many synchronous requests computing (see Retry-After)"},
        200: {"content": {"image/png": {"schema": {"type": "string", "format": "binary"}}}},
    },
)
async def study_figure(
    study_id: str,
    name: Annotated[str, Path(description="the figure", json_schema_extra={"enum": list(FIGURES)})],
    key: CurrentKey,
    sessions: SessionsDep,
    reads: ReadsDep,
    manager: ManagerDep,
    request: Request,
) -> Response:
    """PNG plots: ``unstable-vs-patch`` (fraction vs patch size, one line per sigma) and ``unstable-vs-sigma``.

    At most 12 panels (one per mu) of at most 8 curves each. A figure is rendered once per study,
    by a worker under the synchronous requests' cap (``429`` when it is full), and kept.
    """
    if name not in FIGURES:
        raise ApiError(404, f"no figure {name!r}; available: {', '.join(FIGURES)}")
    study = await _owned(reads, study_id, key.id)
    if study.status in store.ACTIVE:
        await _finished_points(sessions, study)  # 409: not ended
    cache: FigureCache = request.app.state.figures

    async def render() -> bytes:
        points = await _finished_points(sessions, study)
        if not points:
            raise ApiError(409, f"study {study.id} has no finished grid points to plot")
        png: bytes = await manager.sync.run(render_figure, name, [_point_dict(p, study.grid) for p in points])
        return png

    png = await cache.get((study.id, name), render)
    return Response(png, media_type="image/png")
