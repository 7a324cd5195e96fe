"""Route of ``/v1/sensitivity``: the lock-in pair's sensitivity to the column moduli (spec section 13), synchronous."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response
from starlette.concurrency import run_in_threadpool

from squeal_model.sensitivity import PAIR_SWEEP_MU

from ..errors import RequestInvalidError
from ..jobs.tasks import sensitivity_task
from ..schemas import SensitivityCreate, SensitivityPublic
from .analyses import _ERRORS, _prepare, _run
from .deps import CurrentKey, ManagerDep, SettingsDep

__all__ = ["router"]

router = APIRouter(prefix="/v1", tags=["analyses"])


@router.post("/sensitivity", response_model=SensitivityPublic, summary="Sensitivity of lock-in", responses=_ERRORS)
async def create_sensitivity(
    body: SensitivityCreate, key: CurrentKey, settings: SettingsDep, manager: ManagerDep, request: Request
) -> Response:
    """``dQ/dE_j`` of the lock-in pair for every column (the ``squeal sensitivity --json`` object).

    ``Q`` is the pair's growth rate when it is locked in, otherwise its frequency gap. The field is
    homogeneous (``field`` null) or random as in ``POST /v1/analyses``. Without ``pair`` the pair is
    found by a homogeneous sweep of 101 friction coefficients, which counts against the sweeps' limits
    (points, and points x cells).
    """
    if body.pair is None and settings.max_sweep_points < PAIR_SWEEP_MU.size:
        raise RequestInvalidError(
            ("body", "pair"),
            f"finding the default pair sweeps {PAIR_SWEEP_MU.size} friction coefficients; the limit is "
            f"{settings.max_sweep_points} (SQUEAL_MAX_SWEEP_POINTS): give the pair",
        )
    params, modulus = await run_in_threadpool(_prepare, body, settings)
    cost = PAIR_SWEEP_MU.size * params.nx * params.nz
    if body.pair is None and cost > settings.max_sweep_cost:
        raise RequestInvalidError(
            ("body", "pair"),
            f"finding the default pair sweeps {PAIR_SWEEP_MU.size} friction coefficients x {params.nx * params.nz} "
            f"cells = {cost}; the limit is {settings.max_sweep_cost} (SQUEAL_MAX_SWEEP_COST): give the pair or "
            "use fewer cells",
        )
    return await _run(
        manager.sync,
        sensitivity_task,
        params,
        mu=body.mu,
        modulus_pa=modulus,
        pair=None if body.pair is None else (body.pair[0], body.pair[1]),
        tolerance=body.tolerance,
        disconnected=request.is_disconnected,
        stoppable=True,
    )
