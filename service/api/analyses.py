"""Routes of ``/v1/analyses`` and ``/v1/sweeps``: synchronous single analyses and friction sweeps."""

from __future__ import annotations

import json
from typing import Annotated, Any

import numpy as np
from fastapi import APIRouter, File, Form, Request, Response, UploadFile
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool

from squeal_model import SquealError, mu_grid
from squeal_model.field_source import CorrelatedField, FieldSpec, PatchField, resolve_field
from squeal_model.io import parse_field

from ..errors import RequestInvalidError, from_core
from ..jobs import specs
from ..jobs.manager import JobManager
from ..jobs.sync import SyncWork
from ..jobs.tasks import NonFiniteResultError, analyse_task, as_json, sweep_task
from ..schemas import AnalysisCreate, AnalysisPublic, ErrorPublic, SensitivityCreate, SweepCreate, SweepPublic
from ..settings import Settings
from .deps import CurrentKey, ManagerDep, SettingsDep

__all__ = ["router"]

router = APIRouter(prefix="/v1", tags=["analyses"])
_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorPublic, "description": "missing or unknown API key"},
    413: {"model": ErrorPublic, "description": "request body too large"},
    429: {"model": ErrorPublic, "description": "too many synchronous requests computing (see Retry-After)"},
    504: {"model": ErrorPublic, "description": "the computation exceeded the time limit (SQUEAL_SYNC_TIMEOUT_S)"},
}


def _prepare(
    body: AnalysisCreate | SweepCreate | SensitivityCreate, settings: Settings, uploaded: np.ndarray | None = None
) -> Any:
    """Parameters, field and field report of a request, validated in the service (before any task is submitted).

    The report names a correlated field's ``field_tolerance`` and covariance bound (``{}`` when exact):
    the answer adds it (spec section 11 amendment).
    """
    params = specs.model_params(body.preset, body.params, settings)
    if uploaded is not None:
        return params, uploaded, {}
    if body.field is None:
        return params, None, {}
    f = body.field
    spec: FieldSpec
    if f.patch_mm is not None:
        spec = PatchField(sigma_pa=f.sigma_mpa * 1e6, patch_m=f.patch_mm * 1e-3, seed=f.seed)
    else:  # correlated (spec section 11); the schema ensures kernel and correlation_mm
        assert f.kernel is not None and f.correlation_mm is not None
        spec = CorrelatedField(
            f.sigma_mpa * 1e6,
            f.kernel,
            f.correlation_mm * 1e-3,
            f.marginal,
            f.seed,
            field_tolerance=f.field_tolerance,
        )
    try:
        if isinstance(spec, CorrelatedField):
            return (params, *spec.modulus_and_report(params))
        return params, resolve_field(params, spec), {}
    except SquealError as exc:
        raise from_core(exc, grid_prefix=("body", "field")) from None


async def _run(work: SyncWork, fn: Any, *args: Any, report: dict[str, Any] | None = None, **kwargs: Any) -> Response:
    """``fn(*args, **kwargs)`` under the synchronous requests' cap and time limit (:mod:`..jobs.sync`).

    The worker turns the result into JSON (:func:`..jobs.tasks.as_json`): the service only
    passes the bytes on. Pass ``disconnected=request.is_disconnected`` to drop the work of a
    client that has gone. ``report``: keys the answer's JSON object gets besides (the field report).
    """
    try:
        body = await work.run(as_json, fn, *args, **kwargs)
    except SquealError as exc:
        raise from_core(exc) from None
    except specs.NUMERIC_ERRORS as exc:
        raise specs.numerics_error(exc) from None
    except NonFiniteResultError as exc:
        raise RequestInvalidError(("body", "params"), str(exc)) from None
    if report:
        body = body[:-1] + b"," + json.dumps(report, separators=(",", ":")).encode()[1:]
    return Response(body, media_type="application/json")


async def _analyse(
    body: AnalysisCreate, settings: Settings, manager: JobManager, field: np.ndarray | None, request: Request
) -> Response:
    params, modulus, report = await run_in_threadpool(_prepare, body, settings, field)
    return await _run(
        manager.sync,
        analyse_task,
        params,
        report=report,
        mu=body.mu,
        modulus_pa=modulus,
        tolerance=body.tolerance,
        disconnected=request.is_disconnected,
        stoppable=True,
    )


@router.post("/analyses", response_model=AnalysisPublic, summary="One analysis", responses=_ERRORS)
async def create_analysis(
    body: AnalysisCreate, key: CurrentKey, settings: SettingsDep, manager: ManagerDep, request: Request
) -> Response:
    """Static equilibrium and complex modes (the ``squeal analyse --json`` object).

    The field is homogeneous (``field`` null) or random (``field``: sigma, patch, seed, exactly as
    ``squeal analyse --sigma-mpa S --patch-mm P --seed N``).
    """
    return await _analyse(body, settings, manager, None, request)


@router.post(
    "/analyses/upload", response_model=AnalysisPublic, summary="One analysis of an uploaded field", responses=_ERRORS
)
async def create_analysis_upload(
    request: Annotated[
        str, Form(min_length=1, description='the analysis request as JSON, e.g. {"mu": 0.3}; no `field`')
    ],
    field: Annotated[UploadFile, File(description="cell Young moduli (Pa): .npy or CSV, shape (nz, nx)")],
    key: CurrentKey,
    settings: SettingsDep,
    manager: ManagerDep,
    http: Request,
) -> Response:
    """Analyse a user-supplied field (multipart form: ``request`` JSON and ``field`` file)."""
    try:
        body = AnalysisCreate.model_validate_json(request)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise RequestInvalidError(("body", "request", *first["loc"]), first["msg"]) from None
    if body.field is not None:
        raise RequestInvalidError(("body", "request", "field"), "give either a random `field` or an uploaded file")
    data = await field.read()
    params = await run_in_threadpool(specs.model_params, body.preset, body.params, settings)
    try:
        modulus = await run_in_threadpool(lambda: parse_field(data, params, name=f"uploaded field {field.filename!r}"))
    except SquealError as exc:
        raise from_core(exc) from None
    return await _analyse(body, settings, manager, modulus, http)


@router.post("/sweeps", response_model=SweepPublic, summary="A friction sweep", responses=_ERRORS)
async def create_sweep(
    body: SweepCreate, key: CurrentKey, settings: SettingsDep, manager: ManagerDep, request: Request
) -> Response:
    """Modes over ``mu_start..mu_stop`` by ``mu_step`` with the lock-in windows (``squeal sweep --json``)."""
    try:
        mus = mu_grid(body.mu_start, body.mu_stop, body.mu_step)
    except SquealError as exc:
        raise from_core(exc) from None
    if mus.size > settings.max_sweep_points:
        raise RequestInvalidError(
            ("body", "mu_step"),
            f"the sweep has {mus.size} friction coefficients; the limit is {settings.max_sweep_points} "
            "(SQUEAL_MAX_SWEEP_POINTS)",
        )
    params, modulus, report = await run_in_threadpool(_prepare, body, settings)
    cost = mus.size * params.nx * params.nz
    if cost > settings.max_sweep_cost:
        raise RequestInvalidError(
            ("body", "mu_step"),
            f"the sweep has {mus.size} friction coefficients x {params.nx * params.nz} cells = {cost}; the limit is "
            f"{settings.max_sweep_cost} (SQUEAL_MAX_SWEEP_COST): use a larger mu_step or fewer cells",
        )
    return await _run(
        manager.sync,
        sweep_task,
        params,
        mus,
        report=report,
        modulus_pa=modulus,
        tolerance=body.tolerance,
        precision=body.precision,
        disconnected=request.is_disconnected,
        stoppable=True,
    )
