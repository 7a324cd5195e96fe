"""Calibration of model parameters against the paper's results (spec sections 7 and 8).

The printed ``K_d`` and ``J`` cannot give the reported frequencies and ``h``, ``c``
are not printed, so the ``paper`` preset fits them. :func:`calibrate` minimises a
sum of squared, tolerance-scaled residuals with ``scipy.optimize``:

1. homogeneous pad (stage 1, ``least_squares``): the pad-translation frequency
   (7714 Hz) and the coalesced pair (4326 Hz) at ``mu = 0.3``, a lock-in window
   that contains 0.3 and excludes 0.2 and 0.6, and the leading-edge pressure
   (about 1.2 MPa);
2. Monte-Carlo (stage 2, Powell, optional): unstable fractions with common
   random numbers (fixed seeds): 30 % at ``sigma = 1000`` MPa, 1.5 mm patches;
   100 % at 30 MPa and some stable cases at 200 MPa; about 50 % at 5 mm and at
   least 95 % at 0.4 mm for ``sigma = 500`` MPa.

Residuals are scaled by the spec's acceptance (e.g. 2 % of a frequency), so a
residual of magnitude below 1 is inside the acceptance. The targets, their paper
values and bands are those of :data:`squeal_model.paper.targets.TARGETS`, the table
the report reads; the pad-translation mode is picked as there, by participation.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares, minimize

from ..analysis import analyse, mu_grid, sweep
from ..errors import CalibrationError, EquilibriumError, InvalidParameterError
from ..montecarlo import StudyPoint, run_study
from ..params import ModelParams
from .campaign import REFERENCE_MU, SIGMA_SWEEP_PATCH_MM
from .targets import TARGET, Target, pad_translation_mode

__all__ = ["DEFAULT_FIT", "CalibrationResult", "Residual", "calibrate", "residuals"]

DEFAULT_FIT = ("disc_stiffness_n_per_m", "pad_inertia_kg_m2", "friction_arm_m", "pad_offset_m")

# parameters fitted on a log scale (positive, spanning decades)
_LOG = {"disc_stiffness_n_per_m", "pad_inertia_kg_m2", "disc_mass_kg", "pad_mass_kg", "young_modulus_pa"}
_LOG |= {"support_stiffness_1_n_per_m", "support_stiffness_2_n_per_m"}
_MU_GRID = (0.1, 0.7, 0.01)
_MC_SAMPLES = 2000
_MC_SEED = 20140114
# the fraction fitted below 1 where the spec wants "some stable cases" (a margin inside the acceptance)
_SOME_STABLE = 0.995


@dataclass(frozen=True, slots=True)
class Residual:
    """One target: our value, the acceptance band, and the scaled residual that is fitted.

    ``residual`` combines a pull towards the paper's value (scaled so that the
    acceptance is several units wide) with a steep penalty outside a safety band
    inside the acceptance; ``passed`` tells whether ``value`` lies in ``[low, high]``.
    """

    name: str
    paper: str
    value: float
    low: float
    high: float
    residual: float

    @property
    def passed(self) -> bool:
        """Whether the value lies inside the acceptance band."""
        return self.low <= self.value <= self.high

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping."""
        return {
            "name": self.name,
            "paper": self.paper,
            "value": self.value,
            "acceptance": [self.low, self.high],
            "residual": self.residual,
            "passed": self.passed,
        }


def _target(
    name: str,
    paper: str,
    value: float,
    *,
    low: float,
    high: float,
    centre: float | None = None,
    pull: float = 0.0,
    margin: float = 0.0,
) -> Residual:
    """A residual: ``pull * (value - centre) / (high - low)`` plus a hinge outside ``[low+m, high-m]``."""
    width = high - low
    if not math.isfinite(width) or width <= 0:
        width = 1.0
    r = 0.0
    if centre is not None and pull:
        r += pull * (value - centre) / width
    lo, hi = low + margin, high - margin
    r += (max(0.0, lo - value) + max(0.0, value - hi)) / max(margin, 1e-3 * width)
    return Residual(name, paper, value, low, high, r)


@dataclass(frozen=True, slots=True)
class CalibrationResult:
    """Fitted parameters with the residuals of every target."""

    params: ModelParams
    fitted: dict[str, float]
    targets: tuple[Residual, ...]
    cost: float
    evaluations: int

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping."""
        return {
            "fitted": dict(self.fitted),
            "targets": [t.to_dict() for t in self.targets],
            "cost": self.cost,
            "evaluations": self.evaluations,
        }


def _banded(
    t: Target, value: float, *, pull: float = 0.0, margin: float = 0.0, name: str | None = None, scale: float = 1.0
) -> Residual:
    """A residual of ``value`` (in the target's unit times ``scale``) against the band of target ``t``."""
    assert t.low is not None and t.high is not None
    centre = None if t.paper_value is None else t.paper_value * scale
    return _target(
        name or t.name,
        t.paper,
        value,
        low=t.low * scale,
        high=t.high * scale,
        centre=centre,
        pull=pull,
        margin=margin * scale,
    )


def _homogeneous(params: ModelParams) -> list[Residual]:
    at = analyse(params, mu=REFERENCE_MU)
    translation = pad_translation_mode(at)
    others = [m.frequency_hz for m in at.modes if m is not translation]
    pair = 0.5 * (others[0] + others[1])
    f_t, f_p = TARGET["pad_translation_hz"], TARGET["coalesced_pair_hz"]
    assert f_t.paper_value is not None and f_p.paper_value is not None
    out = [
        _banded(f_t, translation.frequency_hz, pull=4.0, margin=0.005 * f_t.paper_value),
        _banded(f_p, pair, pull=4.0, margin=0.005 * f_p.paper_value),
        _banded(TARGET["max_pressure_mpa"], at.equilibrium.max_pressure_pa / 1e6, pull=0.5, margin=0.05),
    ]
    window_target = TARGET["lock_in_window"]
    assert window_target.low is not None and window_target.high is not None
    result = sweep(params, mu_grid(*_MU_GRID), precision=1e-4)
    window = next((w for w in result.lock_in if w.mu_start <= REFERENCE_MU <= w.mu_end), None)
    if window is None:
        # not locked at 0.3: the relative gap of the pair measures the distance to coalescence
        gap = abs(others[1] - others[0]) / f_p.paper_value
        out.append(
            Residual(f"{window_target.name}: contains mu = 0.3", window_target.paper, gap, 0.0, 0.0, 3.0 + gap / 0.002)
        )
        out.append(Residual(f"{window_target.name}: inside (0.2, 0.6)", window_target.paper, math.nan, 0, 0, 0.0))
        return out
    out.append(
        _target(
            f"{window_target.name}: start",
            window_target.paper,
            window.mu_start,
            low=window_target.low,
            high=REFERENCE_MU,
            margin=0.002,
        )
    )
    out.append(
        _target(
            f"{window_target.name}: end",
            window_target.paper,
            window.mu_end,
            low=REFERENCE_MU,
            high=window_target.high,
            margin=0.002,
        )
    )
    return out


def _fraction(params: ModelParams, sigma_mpa: float, patch_mm: float) -> float:
    point = StudyPoint(
        mu=REFERENCE_MU, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=_MC_SAMPLES, seed=_MC_SEED
    )
    return run_study(params, point).unstable_fraction


def _monte_carlo(params: ModelParams) -> list[Residual]:
    first = TARGET["first_stable_sigma_mpa"]
    assert first.low is not None and first.high is not None
    patch = SIGMA_SWEEP_PATCH_MM
    return [
        _banded(TARGET["fraction_sigma_1000"], _fraction(params, 1000, patch), pull=0.5, margin=0.08),
        _target(
            f"{first.name}: none stable at {first.low:g} MPa",
            first.paper,
            _fraction(params, first.low, patch),
            low=1.0,
            high=1.0,
        ),
        _target(
            f"{first.name}: some stable at {first.high:g} MPa",
            first.paper,
            _fraction(params, first.high, patch),
            low=0.0,
            high=_SOME_STABLE,
        ),
        _banded(TARGET["fraction_500_5mm"], _fraction(params, 500, 5.0), pull=0.5, margin=0.06),
        _banded(TARGET["fraction_500_0.4mm"], _fraction(params, 500, 0.4), margin=0.03),
    ]


def residuals(params: ModelParams, *, monte_carlo: bool = True) -> list[Residual]:
    """Scaled residuals of the paper's targets for ``params`` (see module docstring)."""
    out = _homogeneous(params)
    if monte_carlo:
        out += _monte_carlo(params)
    return out


def _encode(params: ModelParams, fit: Sequence[str]) -> np.ndarray:
    return np.array([math.log(getattr(params, n)) if n in _LOG else getattr(params, n) * 1e3 for n in fit])


def _decode(base: ModelParams, fit: Sequence[str], z: np.ndarray) -> ModelParams:
    values = {n: (math.exp(v) if n in _LOG else v * 1e-3) for n, v in zip(fit, z, strict=True)}
    return base.replace(**values)


def calibrate(
    params: ModelParams,
    *,
    fit: Sequence[str] = DEFAULT_FIT,
    monte_carlo: bool = True,
    max_evaluations: int = 400,
    callback: Callable[[int, float], None] | None = None,
) -> CalibrationResult:
    """Fit ``fit`` parameters of ``params`` to the paper's targets.

    Parameters
    ----------
    params
        Starting parameters (also holding every parameter not fitted).
    fit
        Names of the parameters to fit (spec section 7).
    monte_carlo
        Also fit the Monte-Carlo unstable fractions (stage 2).
    max_evaluations
        Budget of model evaluations per stage.
    callback
        Called as ``callback(evaluations, cost)`` after each evaluation.

    Returns
    -------
    CalibrationResult
    """
    names = ModelParams.names()
    for n in fit:
        if n not in names or n in ("nx", "nz"):
            raise InvalidParameterError(n, "cannot be fitted; choose continuous parameters of spec section 7")
    if not fit:
        raise InvalidParameterError("fit", "name at least one parameter to fit")
    fit = tuple(fit)
    count = 0
    best: tuple[float, np.ndarray] = (math.inf, _encode(params, fit))

    def vector(z: np.ndarray, mc: bool) -> np.ndarray:
        nonlocal count, best
        count += 1
        try:
            r = np.array([t.residual for t in residuals(_decode(params, fit, z), monte_carlo=mc)])
        except (EquilibriumError, InvalidParameterError):
            r = np.full(5 + 5 * mc, 1e3)
        cost = float(r @ r)
        if cost < best[0]:
            best = (cost, z.copy())
        if callback is not None:
            callback(count, cost)
        return r

    z0 = _encode(params, fit)

    def stage1(z: np.ndarray) -> np.ndarray:
        r = vector(z, False)
        return r

    def stage2(z: np.ndarray) -> float:
        return float(np.sum(vector(z, True) ** 2))

    least_squares(stage1, z0, x_scale="jac", diff_step=np.full(z0.size, 1e-3), max_nfev=max_evaluations)
    if monte_carlo:
        best = (math.inf, best[1])
        minimize(
            stage2,
            best[1],
            method="Powell",
            options={"maxfev": max_evaluations, "xtol": 1e-3, "ftol": 1e-4},
        )
    cost, z = best
    if not math.isfinite(cost):
        raise CalibrationError("calibration found no parameters with a static equilibrium")
    fitted_params = _decode(params, fit, z)
    return CalibrationResult(
        params=fitted_params,
        fitted={n: float(getattr(fitted_params, n)) for n in fit},
        targets=tuple(residuals(fitted_params, monte_carlo=monte_carlo)),
        cost=cost,
        evaluations=count,
    )
