"""Route of ``/v1/transients``: one synchronous nonlinear transient (spec section 15).

Like the sweeps: the request's limits are checked and its cost counted before any work (``422``
naming the limit), then the transient runs in a worker under the synchronous requests' cap and
time limit (:mod:`..jobs.sync`), which also draws its random field and decimates its series.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from typing import cast

from fastapi import APIRouter, Request, Response
from starlette.concurrency import run_in_threadpool

from squeal_model import InvalidParameterError, ModelParams, SquealError
from squeal_model.transient import DEFAULT_RAMP_STEP_S, MAX_MU, PiecewiseLinear

from ..errors import RequestInvalidError, from_core
from ..jobs import specs
from ..jobs.sync import with_field
from ..jobs.tasks import NonFiniteResultError, as_json
from ..jobs.transient_tasks import transient_task
from ..schemas import AnalysisCreate
from ..settings import Settings
from ..transient_schemas import TransientCreate, TransientPublic
from .analyses import _ERRORS, _prepare
from .deps import CurrentKey, ManagerDep, SettingsDep

__all__ = ["BRANCH_STEP", "STOP_AT_PEAK_HOLD_COST", "ramp_holds", "router", "transient_cost"]

router = APIRouter(prefix="/v1", tags=["analyses"])

#: Step of the friction sweep that names the dominant branch (that of ``squeal_model.transient``).
BRANCH_STEP = 0.005
#: What a ramp hold costs, in holds, when the run stops at its first peak: the core then solves the
#: static equilibrium of every hold too, 512 holds at a time (measured 2026-12-18 at the paper's
#: resolution, a 50 ms ramp stopped at its first peak: 16 s against 15 s without the stop, load 9-10;
#: 1.07 times, rounded up).
STOP_AT_PEAK_HOLD_COST = 2

_LOCATIONS = {
    "mu": ("body", "mu"),
    "duration_s": ("body", "duration_ms"),
    "output_rate_hz": ("body", "output_rate_hz"),
    "perturbation_m": ("body", "perturbation_m"),
    "instability_tolerance": ("body", "tolerance"),
}
_RAMP_POINT = re.compile(r"^(mu|support_displacement_m)\[(\d+)\]\.(time|value)$")


def _location(exc: InvalidParameterError) -> tuple[str | int, ...] | None:
    """The request field a core error of a transient names (``None``: not one of the transient's)."""
    if exc.name in _LOCATIONS:
        return _LOCATIONS[exc.name]
    m = _RAMP_POINT.match(exc.name)
    if m is not None:
        ramp = "mu_ramp" if m.group(1) == "mu" else "support_displacement_ramp"
        return ("body", ramp, int(m.group(2)), 0 if m.group(3) == "time" else 1)
    return None


def _core_error(exc: SquealError) -> RequestInvalidError:
    if isinstance(exc, InvalidParameterError):
        loc = _location(exc)
        if loc is not None:
            return RequestInvalidError(loc, str(exc))
    return from_core(exc, grid_prefix=("body", "field"))


def _ramp(points: Sequence[Sequence[float]] | None) -> list[tuple[float, float]] | None:
    """``[[t_ms, value], ...]`` as the core's ``[(t_s, value), ...]``."""
    return None if points is None else [(t_ms * 1e-3, v) for t_ms, v in points]


def transient_cost(body: TransientCreate, params: ModelParams) -> tuple[int, int]:
    """``(output samples, branch sweep points x cells)`` of a request: what the limits count."""
    samples = math.floor(body.duration_ms * 1e-3 * body.output_rate_hz * (1 + 1e-12)) + 1
    sweep_points = (max(2, math.ceil(body.mu / BRANCH_STEP) + 1) if body.mu > 0 else 1) if body.name_branch else 0
    return samples, sweep_points * params.nx * params.nz


def ramp_holds(duration_s: float, ramps: Sequence[PiecewiseLinear], step_s: float = DEFAULT_RAMP_STEP_S) -> int:
    """How many intervals the core holds ``mu`` and ``u`` over in a run (``squeal_model.transient``'s count).

    Between two points of the tables (within the run) where a value changes, one interval per
    ``step_s``; one where none changes.
    """
    cuts = {0.0, duration_s}
    for table in ramps:
        cuts.update(float(t) for t in table.times_s if 0.0 < t < duration_s)
    edges = sorted(cuts)
    n = 0
    for a, b in itertools.pairwise(edges):
        varies = any(table(a) != table(b) for table in ramps)
        n += max(1, math.ceil((b - a) / step_s)) if varies else 1
    return n


def _check(body: TransientCreate, settings: Settings, params: ModelParams) -> None:
    """The limits and the core's checks of the request, before any work (``422`` naming the field)."""
    if body.duration_ms > settings.max_transient_duration_ms:
        raise RequestInvalidError(
            ("body", "duration_ms"),
            f"{body.duration_ms:g} ms is longer than the limit of {settings.max_transient_duration_ms:g} ms "
            "(SQUEAL_MAX_TRANSIENT_DURATION_MS)",
        )
    samples, sweep_cost = transient_cost(body, params)
    if samples > settings.max_transient_samples:
        raise RequestInvalidError(
            ("body", "output_rate_hz"),
            f"{body.duration_ms:g} ms at {body.output_rate_hz:g} Hz is {samples} output samples; the limit is "
            f"{settings.max_transient_samples} (SQUEAL_MAX_TRANSIENT_SAMPLES): lower the rate or the duration",
        )
    points = sweep_cost // (params.nx * params.nz)
    if points > settings.max_sweep_points:
        raise RequestInvalidError(
            ("body", "name_branch"),
            f"naming the dominant branch sweeps mu 0..{body.mu:g} by {BRANCH_STEP:g}: {points} friction coefficients; "
            f"the limit is {settings.max_sweep_points} (SQUEAL_MAX_SWEEP_POINTS): set name_branch to false",
        )
    if sweep_cost > settings.max_sweep_cost:
        raise RequestInvalidError(
            ("body", "name_branch"),
            f"naming the dominant branch sweeps mu 0..{body.mu:g} by {BRANCH_STEP:g} over {params.nx * params.nz} "
            f"cells = {sweep_cost}; the limit is {settings.max_sweep_cost} (SQUEAL_MAX_SWEEP_COST): "
            "set name_branch to false or use fewer cells",
        )
    tables = []
    for name, start, ramp, bounds in (
        ("mu", body.mu, body.mu_ramp, {"minimum": 0.0, "maximum": MAX_MU, "what": "friction coefficient"}),
        ("support_displacement_m", params.support_displacement_m, body.support_displacement_ramp, {}),
    ):
        try:
            tables.append(PiecewiseLinear.make(name, start, _ramp(ramp), **bounds))  # type: ignore[arg-type]
        except InvalidParameterError as exc:
            loc = _location(exc)
            field = "mu_ramp" if name == "mu" else "support_displacement_ramp"
            raise RequestInvalidError(loc if loc is not None and len(loc) > 2 else ("body", field), str(exc)) from None
    holds = ramp_holds(body.duration_ms * 1e-3, tables)
    ramped = holds > 1 and not all(t.constant for t in tables)
    cost = holds * (STOP_AT_PEAK_HOLD_COST if body.stop_at_first_peak and ramped else 1)
    if cost > settings.max_transient_ramp_holds:
        extra = (
            f" x {STOP_AT_PEAK_HOLD_COST} (stop_at_first_peak solves each hold's equilibrium too) = {cost}"
            if cost != holds
            else ""
        )
        raise RequestInvalidError(
            ("body", "mu_ramp" if body.mu_ramp else "support_displacement_ramp"),
            f"the ramps hold mu and u over {holds} intervals of at most {DEFAULT_RAMP_STEP_S * 1e6:g} us, each with "
            f"its own modes{extra}; the limit is {settings.max_transient_ramp_holds} "
            "(SQUEAL_MAX_TRANSIENT_RAMP_HOLDS): ramp over a shorter time",
        )


@router.post("/transients", response_model=TransientPublic, summary="A nonlinear transient", responses=_ERRORS)
async def create_transient(
    body: TransientCreate, key: CurrentKey, settings: SettingsDep, manager: ManagerDep, request: Request
) -> Response:
    """The nonlinear time response from the perturbed static equilibrium (spec section 15).

    ``summary`` is the ``squeal transient --json`` object; ``series`` the output series decimated
    to at most ``series_points`` samples (the two extreme disc displacements of each block, so the
    envelope survives), ``envelope`` the envelope at the extrema of the disc displacement. Ramps of
    ``mu`` and of the support displacement are ``[[t_ms, value], ...]`` after ``t = 0``, as
    ``squeal transient --mu-ramp``. ``duration_ms x output_rate_hz`` is capped
    (``SQUEAL_MAX_TRANSIENT_SAMPLES``) and counted before any work.
    """
    # _prepare reads the fields every model request shares (preset, params, field)
    params, modulus = await run_in_threadpool(_prepare, cast(AnalysisCreate, body), settings)
    _check(body, settings, params)
    try:
        data = await manager.sync.run(
            as_json,
            with_field,
            transient_task,
            params,
            mu=body.mu,
            duration_s=body.duration_ms * 1e-3,
            modulus_pa=modulus,
            perturbation_m=body.perturbation_m,
            mu_ramp=_ramp(body.mu_ramp),
            support_displacement_ramp=_ramp(body.support_displacement_ramp),
            output_rate_hz=body.output_rate_hz,
            stop_at_first_peak=body.stop_at_first_peak,
            name_branch=body.name_branch,
            tolerance=body.tolerance,
            series_points=body.series_points,
            disconnected=request.is_disconnected,
            stoppable=True,
        )
    except SquealError as exc:
        raise _core_error(exc) from None
    except specs.NUMERIC_ERRORS as exc:
        raise specs.numerics_error(exc) from None
    except NonFiniteResultError as exc:
        raise RequestInvalidError(("body", "params"), str(exc)) from None
    return Response(data, media_type="application/json")
