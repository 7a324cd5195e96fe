"""Routes of ``/v1/uq``: submit, inspect, follow, fetch and cancel uncertainty propagations.

A job is one :func:`squeal_model.uq.run_uq` call (spec section 16) run by a worker
(:mod:`..jobs.uq`); its limits are counted on the request before anything runs.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import StreamingResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

from squeal_model import SquealError
from squeal_model.errors import InvalidParameterError
from squeal_model.uq import UQModel

from ..db import as_utc
from ..errors import ApiError, RequestInvalidError, from_core
from ..jobs import store
from ..jobs import uq as jobs
from ..schemas import ErrorPublic, Progress
from ..settings import Settings
from ..uq_models import UQJob
from .deps import CurrentKey, SessionsDep, SettingsDep
from .queued import Cursor, StatusFilter, next_cursor, submit
from .streams import event_stream, events_responses

__all__ = ["UQCreate", "UQJobPublic", "UQJobsPublic", "router", "uq_spec"]

router = APIRouter(prefix="/v1/uq", tags=["uncertainty"])

_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorPublic, "description": "missing or unknown API key"},
    404: {"model": ErrorPublic, "description": "no such uncertainty job for this key"},
}
_LINKS = {
    "GetUq": ("get_uq", "its status and progress"),
    "FollowUq": ("follow_uq", "its progress as Server-Sent Events"),
    "GetUqResult": ("get_uq_result", "its result once it has succeeded"),
    "GetUqResultCsv": ("get_uq_result_csv", "its model runs as CSV once it has succeeded"),
    "CancelUq": ("cancel_uq", "cancel it"),
}
_EXAMPLE_SPEC: dict[str, Any] = {
    "preset": "paper",
    "params": {"nx": 30, "nz": 20},
    "inputs": {"mu": {"dist": "uniform", "low": 0.25, "high": 0.35}},
    "quantity": "unstable",
}


class UQCreate(BaseModel):
    """An uncertainty propagation: a description (``squeal uq``'s JSON), a method, samples and a seed."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,  # as the other requests: no coercion (true is not a seed, "64" not a sample count)
        json_schema_extra={
            "examples": [
                {"spec": _EXAMPLE_SPEC, "method": "mc", "samples": 200, "seed": 1},
                {"spec": _EXAMPLE_SPEC, "method": "sobol", "samples": 64, "seed": 2},
            ]
        },
    )

    spec: dict[str, Any] = Field(
        max_length=64,
        description=(
            "the uncertainty description of `squeal uq` (keys `preset`, `params`, `inputs`, `field`, `quantity`, "
            "`threshold`, ...; docs/uq.md); checked by the core (`422` with its message)"
        ),
    )
    method: Literal["mc", "qmc", "sobol", "subset", "pce"] = Field(default="mc", description="estimator")
    samples: int = Field(ge=2, le=10_000_000, description="samples (base samples of sobol, per level of subset)")
    seed: int = Field(default=0, ge=0, le=2**63 - 1, description="seed of the input draws and fields")


class UQJobPublic(BaseModel):
    """The status of an uncertainty job; ``progress`` counts model runs."""

    id: str
    status: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    method: str
    samples: int
    seed: int
    spec: dict[str, Any]
    model_evaluations: int = Field(description="model runs the method makes (counted against the limits)")
    progress: Progress
    created_at: datetime
    started_at: datetime | None = None
    finished_at: datetime | None = None
    error: str | None = None


class UQJobsPublic(BaseModel):
    """A page of uncertainty jobs, newest first."""

    data: list[UQJobPublic]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page; null on the last page")


def uq_spec(body: UQCreate, settings: Settings) -> jobs.UQRequest:
    """Check a request with the core and against the limits (model runs, runs x cells); nothing runs."""
    loc = ("body", "spec")
    try:
        model = UQModel(body.spec, seed=body.seed)
        if not model.names:
            raise InvalidParameterError("inputs", "give at least one uncertain input")
        if body.method in ("subset", "pce") and model.random_field:
            raise InvalidParameterError(
                "method",
                f"{body.method} needs a deterministic model: a random field (sigma > 0) is not an input it can "
                "follow; use mc, qmc or sobol, or a homogeneous pad",
            )
        if body.method == "subset" and model.spec.quantity != "unstable" and not model.threshold > 0:
            raise InvalidParameterError("threshold", "subset simulation of this quantity needs a threshold > 0")
    except InvalidParameterError as exc:
        where = ("body", "method") if exc.name == "method" else (*loc, *exc.name.split("."))
        raise RequestInvalidError(where, str(exc)) from None
    except SquealError as exc:
        raise from_core(exc) from None
    cells = model.base.nx * model.base.nz
    if cells > settings.max_cells:
        raise RequestInvalidError(
            (*loc, "params"),
            f"nx * nz = {model.base.nx} * {model.base.nz} = {cells} springs exceeds the limit of "
            f"{settings.max_cells} (SQUEAL_MAX_CELLS)",
        )
    runs = jobs.model_evaluations(model, body.method, body.samples)
    if runs > settings.max_total_samples:
        raise RequestInvalidError(
            ("body", "samples"),
            f"{body.method} with {body.samples} samples makes {runs} model runs; the limit is "
            f"{settings.max_total_samples} (SQUEAL_MAX_TOTAL_SAMPLES)",
        )
    if runs * cells > settings.max_study_cost:
        raise RequestInvalidError(
            ("body", "samples"),
            f"{runs} model runs x {cells} cells = {runs * cells} exceeds the limit of {settings.max_study_cost} "
            "(SQUEAL_MAX_STUDY_COST)",
        )
    return jobs.UQRequest(
        spec=model.spec.model_dump(mode="json"),
        method=body.method,
        samples=body.samples,
        seed=body.seed,
        evaluations=runs,
    )


def job_public(job: UQJob) -> UQJobPublic:
    """The public view of a stored job."""
    created = as_utc(job.created_at)
    assert created is not None
    return UQJobPublic(
        id=job.id,
        status=job.status,  # type: ignore[arg-type]
        method=job.method,
        samples=job.samples,
        seed=job.seed,
        spec=job.spec,
        model_evaluations=job.evaluations,
        progress=Progress(done=job.done_evaluations, total=job.evaluations),
        created_at=created,
        started_at=as_utc(job.started_at),
        finished_at=as_utc(job.finished_at),
        error=job.error,
    )


def _driver(request: Request) -> jobs.UQDriver:
    driver: jobs.UQDriver = request.app.state.uq
    return driver


async def _owned(sessions: store.Sessions, job_id: str, key_id: int, *, with_result: bool = False) -> UQJob:
    job = await run_in_threadpool(lambda: jobs.get_job(sessions, job_id, with_result=with_result))
    if job is None or job.key_id != key_id:
        raise ApiError(404, f"no uncertainty job {job_id!r} for this API key")
    return job


@router.post(
    "",
    status_code=202,
    response_model=UQJobPublic,
    summary="Submit an uncertainty propagation",
    operation_id="create_uq",
    responses={
        202: {
            "description": "the job, queued",
            "links": {
                name: {
                    "operationId": op,
                    "parameters": {"job_id": "$response.body#/id"},
                    "description": f"the `id` of the answer is the `job_id` of {op}: {what}",
                }
                for name, (op, what) in _LINKS.items()
            },
        },
        **_ERRORS,
        413: {"model": ErrorPublic, "description": "request body too large"},
        429: {"model": ErrorPublic, "description": "too many unfinished jobs for this key (see Retry-After)"},
    },
)
async def create_uq(
    body: UQCreate,
    request: Request,
    response: Response,
    key: CurrentKey,
    sessions: SessionsDep,
    settings: SettingsDep,
    idempotency_key: Annotated[str | None, Header(min_length=1, max_length=255)] = None,
) -> UQJobPublic:
    """Queue one `squeal uq` run (the probability of the event with its 95 % interval; Sobol' indices, ...).

    The description is checked by the core and the limits counted on the method's model runs
    (``sobol``: ``N (d + 2)``) before anything runs. Repeating a request with the same
    ``Idempotency-Key`` and body returns the same job.
    """
    req = await run_in_threadpool(uq_spec, body, settings)
    job, created = await submit(
        jobs.create_job,
        sessions,
        key.id,
        req,
        request_hash=jobs.request_hash(req),
        idempotency_key=idempotency_key,
        settings=settings,
    )
    if created:
        _driver(request).launch(job.id)
    response.headers["Location"] = f"/v1/uq/{job.id}"
    return job_public(job)


@router.get(
    "",
    response_model=UQJobsPublic,
    summary="List your uncertainty jobs",
    operation_id="list_uq",
    responses={401: _ERRORS[401]},
)
async def list_uq(
    key: CurrentKey,
    sessions: SessionsDep,
    limit: Annotated[int, Query(ge=1, le=100, description="jobs per page")] = 20,
    cursor: Cursor = None,
    status: Annotated[StatusFilter | None, Query(description="only jobs with this status")] = None,
) -> UQJobsPublic:
    """The caller's uncertainty jobs, newest first (as `GET /v1/studies`: pages of `limit`, `next_cursor`)."""
    rows, nxt = await run_in_threadpool(jobs.list_jobs, sessions, key.id, limit=limit, before_seq=cursor, status=status)
    return UQJobsPublic(data=[job_public(j) for j in rows], next_cursor=next_cursor(nxt))


@router.get(
    "/{job_id}",
    response_model=UQJobPublic,
    summary="Status of an uncertainty job",
    responses=_ERRORS,
    operation_id="get_uq",
)
async def get_uq(job_id: str, key: CurrentKey, sessions: SessionsDep) -> UQJobPublic:
    """Status, progress (model runs) and timestamps."""
    return job_public(await _owned(sessions, job_id, key.id))


@router.delete(
    "/{job_id}",
    response_model=UQJobPublic,
    summary="Cancel an uncertainty job",
    operation_id="cancel_uq",
    responses={**_ERRORS, 409: {"model": ErrorPublic, "description": "the job has already ended"}},
)
async def cancel_uq(job_id: str, request: Request, key: CurrentKey, sessions: SessionsDep) -> UQJobPublic:
    """Cancel a queued or running job; its worker task is stopped."""
    job = await _owned(sessions, job_id, key.id)
    if job.status in ("succeeded", "failed"):
        raise ApiError(409, f"uncertainty job {job_id} has already {job.status}; nothing to cancel")
    cancelled = await run_in_threadpool(jobs.cancel_job, sessions, job_id, key.id)
    if cancelled is None:
        raise ApiError(404, f"no uncertainty job {job_id!r} for this API key")
    await _driver(request).cancel(job_id)
    return job_public(cancelled)


@router.get(
    "/{job_id}/events",
    summary="Follow an uncertainty job (Server-Sent Events)",
    operation_id="follow_uq",
    responses={**_ERRORS, **events_responses("UQJobPublic", "job")},
    response_class=StreamingResponse,
)
async def uq_events(job_id: str, request: Request, key: CurrentKey, sessions: SessionsDep) -> StreamingResponse:
    """Progress as Server-Sent Events until the job ends (as ``/v1/studies/{id}/events``).

    A ``progress`` event whenever the progress changes, then one ``end`` event with the final
    status, a ``stopping`` event when the server shuts down first (the job runs again at its next
    start), or a ``revoked`` event when the key is revoked meanwhile (within
    :data:`.streams.KEY_RECHECK_S` seconds).
    """
    await _owned(sessions, job_id, key.id)

    async def read() -> UQJobPublic | None:
        job = await run_in_threadpool(jobs.get_job, sessions, job_id)
        return None if job is None or job.key_id != key.id else job_public(job)

    return event_stream(request, job_id, key.id, read, poll_s=0.5)


_RESULT_ERRORS = {**_ERRORS, 409: {"model": ErrorPublic, "description": "the job has not succeeded"}}


def _succeeded(job: UQJob) -> None:
    if job.status != "succeeded":
        detail = f"uncertainty job {job.id} is {job.status}"
        if job.error:
            detail += f" ({job.error})"
        raise ApiError(409, detail + "; the result exists once it has succeeded")


@router.get(
    "/{job_id}/result",
    summary="Result",
    operation_id="get_uq_result",
    responses={
        **_RESULT_ERRORS,
        200: {
            "description": "`squeal uq --json`: `probability`, its `interval` (95 %), `model_evaluations`, "
            "`convergence`, and the method's keys (sobol: `first`, `total`; subset: `cov`, `levels`; pce: `q2`)",
            "content": {"application/json": {"schema": {"type": "object"}}},
        },
    },
)
async def uq_result(job_id: str, key: CurrentKey, sessions: SessionsDep) -> dict[str, Any]:
    """The result of a succeeded job (``UQResult.to_dict``; a non-finite number is ``null``)."""
    job = await _owned(sessions, job_id, key.id, with_result=True)
    _succeeded(job)
    assert job.result is not None
    return job.result


@router.get(
    "/{job_id}/result.csv",
    summary="Model runs as CSV",
    operation_id="get_uq_result_csv",
    response_class=Response,
    responses={**_RESULT_ERRORS, 200: {"content": {"text/csv": {"schema": {"type": "string"}}}}},
)
async def uq_result_csv(job_id: str, key: CurrentKey, sessions: SessionsDep) -> Response:
    """One row per model run: ``run``, the uncertain inputs, the quantity (``sobol``: the Saltelli design).

    Streamed from the database a few blocks of runs at a time. ``subset`` keeps no runs: its CSV
    is the one-row summary (``method``, ``probability``, ``ci95_low``, ``ci95_high``, ``model_evaluations``).
    """
    job = await _owned(sessions, job_id, key.id, with_result=True)
    _succeeded(job)
    headers = {"Content-Disposition": f'attachment; filename="uq-{job.id}.csv"'}
    if job.run_blocks is not None:
        return StreamingResponse(
            jobs.stream_runs(sessions, job.id, job.run_blocks), media_type="text/csv", headers=headers
        )
    r = job.result or {}
    low, high = r.get("interval", [None, None])
    text = (
        "method,probability,ci95_low,ci95_high,model_evaluations\n"
        f"{r.get('method')},{r.get('probability')!r},{low!r},{high!r},{r.get('model_evaluations')}\n"
    )
    return Response(text, media_type="text/csv", headers=headers)
