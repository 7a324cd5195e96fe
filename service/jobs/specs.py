"""Validation of requests against the core and the configured limits (raises ``RequestInvalidError``)."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from squeal_model import ModelParams, SquealError, StudyPoint, make_params
from squeal_model.contact import solve_equilibrium_batch
from squeal_model.fields import column_stiffness
from squeal_model.modes import complex_modes_batch, validate_tolerance
from squeal_model.montecarlo import DEFAULT_AUDIBLE_VELOCITY_M_PER_S
from squeal_model.transient import DEFAULT_PERTURBATION_M

from ..errors import RequestInvalidError, from_core
from ..schemas import StudyCreate
from ..settings import Settings
from .store import StudySpec

__all__ = [
    "NUMERIC_ERRORS",
    "TRANSIENT_CELLS_PER_MS",
    "model_params",
    "numerics_error",
    "probe_mus",
    "probe_numerics",
    "request_hash",
    "study_cost",
    "study_point",
    "study_spec",
]


def study_point(
    grid: Mapping[str, Any], mu: float, sigma_mpa: float, size_mm: float, n_samples: int, seed: int
) -> StudyPoint:
    """The core's study point of one grid point (``size_mm``: patch edge or correlation length)."""
    if "correlation_mm" in grid:  # correlated fields (spec section 11)
        return StudyPoint(
            mu=mu,
            sigma_pa=sigma_mpa * 1e6,
            kernel=grid["kernel"],
            correlation_m=size_mm * 1e-3,
            marginal=grid.get("marginal", "truncnormal"),
            n_samples=n_samples,
            seed=seed,
            field_tolerance=grid.get("field_tolerance", 0.0),
        )
    return StudyPoint(mu=mu, sigma_pa=sigma_mpa * 1e6, patch_m=size_mm * 1e-3, n_samples=n_samples, seed=seed)


def model_params(preset: str, overrides: dict[str, float | int], settings: Settings) -> ModelParams:
    """Build the model parameters of a request; ``422`` naming the field when they are invalid."""
    try:
        params = make_params(preset, overrides)
    except SquealError as exc:
        raise from_core(exc) from None
    cells = params.nx * params.nz
    if cells > settings.max_cells:
        raise RequestInvalidError(
            ("body", "params", "nx" if "nx" in overrides else "nz"),
            f"nx * nz = {params.nx} * {params.nz} = {cells} springs exceeds the limit of {settings.max_cells} "
            "(SQUEAL_MAX_CELLS)",
        )
    return params


NUMERIC_ERRORS = (np.linalg.LinAlgError, ArithmeticError, RuntimeWarning)
"""Errors of the numerics (not raised on purpose by the core) that bad parameter values cause
(``RuntimeWarning`` where warnings are errors)."""


def numerics_error(exc: BaseException) -> RequestInvalidError:
    """The ``422`` for parameters on which the numerics break down."""
    return RequestInvalidError(
        ("body", "params"),
        f"the model cannot be solved with these parameters ({type(exc).__name__}: {exc}); "
        "check their magnitudes (SI units)",
    )


PROBE_MAX_COLUMNS = 1 << 20
"""Friction coefficients x columns (``nx``) the submit-time probe solves at most; it solves at most
:data:`PROBE_CHUNK_COLUMNS` of them at once (its memory: a few arrays of that many numbers; 10 MB
at 1000 friction coefficients x 1000 columns, 31-140 ms, measured 2026-12-18)."""
PROBE_CHUNK_COLUMNS = 1 << 20


def probe_mus(mus: list[float], nx: int) -> list[float]:
    """The friction coefficients the probe solves, in increasing order.

    All of ``mus`` within :data:`PROBE_MAX_COLUMNS` columns, else as many as fit spread evenly
    over them, the smallest and the largest included.
    """
    ordered = sorted(set(mus))
    budget = max(2, PROBE_MAX_COLUMNS // max(nx, 1))
    if len(ordered) <= budget:
        return ordered
    picks = np.unique(np.linspace(0, len(ordered) - 1, budget).round().astype(int))
    return [ordered[i] for i in picks]


def probe_numerics(params: ModelParams, mus: list[float], tolerance: float) -> None:
    """Solve the homogeneous model's equilibrium and modes at ``mus``; ``422`` when the numerics break down.

    Overflow, division by zero and invalid operations count as a breakdown (``numpy`` errors,
    not warnings), as do non-finite frequencies or growth rates. The probe works on the columns
    only (no cell field, no pressure map) and is bounded: at most :data:`PROBE_MAX_COLUMNS`
    friction coefficients x columns (:func:`probe_mus`), :data:`PROBE_CHUNK_COLUMNS` at once.
    A point whose numerics break down at a friction coefficient the probe skipped fails in its
    worker with the same message.
    """
    probed = probe_mus(mus, params.nx)
    chunk = max(1, PROBE_CHUNK_COLUMNS // params.nx)
    try:
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            tol = validate_tolerance(tolerance)
            # every column of a homogeneous pad: the stiffness of one column of nz cells at E0
            column = column_stiffness(params, np.full((params.nz, 1), params.young_modulus_pa))
            k = np.broadcast_to(column, (params.nx,))
            for a in range(0, len(probed), chunk):
                mu = np.array(probed[a : a + chunk], dtype=float)
                eq = solve_equilibrium_batch(params, np.broadcast_to(k, (mu.size, params.nx)), mu)
                modes = complex_modes_batch(params, eq.stiffness, tolerance=tol, vectors=True)
                finite = np.isfinite(modes.frequency_hz).all() and np.isfinite(modes.growth_rate_per_s).all()
                if not finite:
                    raise ArithmeticError("non-finite modes")
    except SquealError as exc:
        raise from_core(exc) from None
    except NUMERIC_ERRORS as exc:
        raise numerics_error(exc) from None


TRANSIENT_CELLS_PER_MS = 850_000
"""The cost of one transient sample per millisecond of its maximum duration, in the study cost's unit
(samples x cells). Measured 2026-12-18 with benchmarks/transient_study_cost.py (paper preset, mu 0.3,
300 MPa patches of 2 mm, 1000 samples, one thread, CPU time): a millisecond of transient is worth
8.1-8.5e5 cells of modal work at 1000 samples (1.8e5 at 64, where a point's fixed cost is spread over
few samples), so the larger, rounded up, is counted. A sample runs to its first peak or the maximum,
so the maximum is what is counted: at 50 ms a transient sample costs about 700 modal ones."""


def study_cost(n_points: int, samples: int, cells: int, transient_max_ms: float | None) -> int:
    """Samples x (cells + the transient's cost in cells) of a study, what SQUEAL_MAX_STUDY_COST bounds."""
    extra = 0 if transient_max_ms is None else math.ceil(TRANSIENT_CELLS_PER_MS * transient_max_ms)
    return n_points * samples * (cells + extra)


def study_spec(body: StudyCreate, settings: Settings) -> StudySpec:
    """Check a study request against the core and the limits; return what to store."""
    params = model_params(body.preset, body.params, settings)
    grid = body.grid
    n_points = len(grid.mu) * len(grid.sigma_mpa) * len(grid.sizes())
    if body.samples > settings.max_samples_per_point:
        raise RequestInvalidError(
            ("body", "samples"),
            f"{body.samples} samples per grid point exceeds the limit of {settings.max_samples_per_point} "
            "(SQUEAL_MAX_SAMPLES_PER_POINT)",
        )
    if n_points > settings.max_grid_points:
        raise RequestInvalidError(
            ("body", "grid"),
            f"the grid has {len(grid.mu)} x {len(grid.sigma_mpa)} x {len(grid.sizes())} = {n_points} points; "
            f"the limit is {settings.max_grid_points} (SQUEAL_MAX_GRID_POINTS)",
        )
    if n_points * body.samples > settings.max_total_samples:
        raise RequestInvalidError(
            ("body", "samples"),
            f"{n_points} grid points x {body.samples} samples = {n_points * body.samples} samples exceeds the "
            f"limit of {settings.max_total_samples} per study (SQUEAL_MAX_TOTAL_SAMPLES)",
        )
    cells = params.nx * params.nz
    cost = study_cost(n_points, body.samples, cells, body.transient_max_ms)
    if cost > settings.max_study_cost:
        per_sample = f"{cells} cells"
        if body.transient_max_ms is not None:
            per_sample = (
                f"({cells} cells + {body.transient_max_ms:g} ms of transient x {TRANSIENT_CELLS_PER_MS} cells per ms)"
            )
        raise RequestInvalidError(
            ("body", "samples"),
            f"{n_points} grid points x {body.samples} samples x {per_sample} = {cost} "
            f"exceeds the limit of {settings.max_study_cost} per study (SQUEAL_MAX_STUDY_COST)",
        )
    stored = grid.stored()
    try:
        for mu in grid.mu:
            for sigma in grid.sigma_mpa:
                for size in grid.sizes():
                    study_point(stored, mu, sigma, size, body.samples, body.seed).validate(params)
    except SquealError as exc:
        raise from_core(exc) from None
    # The homogeneous model at the friction coefficients (bounded: see probe_numerics).
    probe_numerics(params, list(grid.mu), body.tolerance)
    return StudySpec(
        preset=body.preset,
        params=dict(body.params),
        grid=stored,
        samples=body.samples,
        seed=body.seed,
        tolerance=body.tolerance,
        chunk_samples=settings.chunk_samples,
        transient=_transient_options(body),
    )


def _transient_options(body: StudyCreate) -> dict[str, float] | None:
    """What a transient study stores of its options (spec section 15), or None for a modal study."""
    if body.transient_max_ms is None:
        return None
    audible = body.audible_velocity_m_per_s
    return {
        "max_duration_s": body.transient_max_ms * 1e-3,
        "audible_velocity_m_per_s": DEFAULT_AUDIBLE_VELOCITY_M_PER_S if audible is None else audible,
        "perturbation_m": DEFAULT_PERTURBATION_M,
    }


def request_hash(body: StudyCreate) -> str:
    """SHA-256 of the canonical JSON of a validated request (for ``Idempotency-Key``)."""
    # a modal study's hash is the one it had before transient studies existed
    unset = {k for k in ("transient_max_ms", "audible_velocity_m_per_s") if getattr(body, k) is None}
    canonical = json.dumps(body.model_dump(mode="json", exclude=unset), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()
