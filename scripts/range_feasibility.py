"""Search every allowed calibration for the paper's sigma = 1000 MPa frequency ranges.

Spec section 7 lets the ``paper`` preset differ from the printed values only in
``K_d``, ``J``, ``h`` and ``c``. This script searches that whole box globally
(``scipy.optimize.differential_evolution``) for the set that comes closest to the
three frequency ranges of spec section 8 at ``sigma = 1000 MPa``, patch 1.5 mm,
``mu = 0.3`` (each end within ±3 % of the paper's, as in ``squeal_model.paper.targets``)
while keeping the homogeneous targets (frequencies within ±2 %, locked in at
``mu = 0.3``, stable at 0.2 and 0.6). By default the Monte-Carlo unstable
fractions are left out (can the ranges be met at all?); ``--fractions`` requires
them too.

It then prints the best set with the report's own verdicts on every range target,
and the ranges of the ``paper`` preset at half the spec's contact-stiffness
dispersion (``sigma = 500 MPa`` at 1.5 mm, and ``sigma = 1000 MPa`` at 0.7 mm).

    .venv/bin/python scripts/range_feasibility.py [--seed 0] [--maxiter 60] [--popsize 20] [--fractions]

About 10 minutes on one core of the 2-core development machine. The result of a
run is recorded in docs/calibration.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass

import numpy as np
from scipy.optimize import differential_evolution

from squeal_model import (
    ModelParams,
    SquealError,
    StudyPoint,
    column_stiffness,
    complex_modes_batch,
    homogeneous_field,
    make_params,
    run_study,
    solve_equilibrium_batch,
)
from squeal_model.paper.campaign import DEFAULT_SAMPLES, DEFAULT_SEED, StudyCache
from squeal_model.paper.targets import DISPERSION_CONDITIONS_MPA_MM, sigma1000_frequency_targets

#: The paper's ranges at sigma = 1000 MPa, 1.5 mm, by mode in frequency order (Hz).
PAPER_RANGES = ((4035.0, 4387.0), (4286.0, 4387.0), (7568.0, 7830.0))
RANGE_TOLERANCE = 0.03
#: Search box: log10 K_d (N/m), log10 J (kg m^2), h (mm), c (mm).
BOUNDS = ((math.log10(2e9), math.log10(4.5e9)), (math.log10(5e-6), math.log10(5e-5)), (5.0, 40.0), (-10.0, 10.0))
_MU = np.arange(0.1, 0.7 + 1e-9, 0.0005)
_INFEASIBLE = 1e3


@dataclass(frozen=True)
class Evaluation:
    """Range excess (percent beyond ±3 %, summed over the six ends) and homogeneous penalty."""

    range_excess_pct: float
    homogeneous_penalty: float
    ranges_hz: tuple[tuple[float, float], ...]

    @property
    def cost(self) -> float:
        """The objective: range excess plus a steep homogeneous penalty."""
        return self.range_excess_pct + 100.0 * self.homogeneous_penalty


def params_of(y: np.ndarray) -> ModelParams:
    """The ``paper`` preset with the four calibrated parameters taken from a search vector."""
    return make_params(
        "paper",
        {
            "disc_stiffness_n_per_m": 10 ** float(y[0]),
            "pad_inertia_kg_m2": 10 ** float(y[1]),
            "friction_arm_m": float(y[2]) * 1e-3,
            "pad_offset_m": float(y[3]) * 1e-3,
        },
    )


def _excess(value: float, reference: float, tolerance: float) -> float:
    """How far ``value`` lies outside ``reference * (1 ± tolerance)``, relative to ``reference``."""
    return max(0.0, abs(value / reference - 1.0) - tolerance)


def homogeneous_penalty(params: ModelParams) -> float:
    """Zero when the homogeneous pad meets spec section 8's frequency and stability targets."""
    k0 = column_stiffness(params, homogeneous_field(params))
    eq = solve_equilibrium_batch(params, np.repeat(k0[None], len(_MU), axis=0), _MU)
    modes = complex_modes_batch(params, eq.stiffness)
    at = {mu: int(np.argmin(abs(_MU - mu))) for mu in (0.2, 0.3, 0.6)}
    f = modes.frequency_hz[at[0.3]]
    penalty = _excess(f[2], 7714.0, 0.02) + _excess(0.5 * (f[0] + f[1]), 4326.0, 0.02)
    unstable = modes.system_unstable
    if not unstable[at[0.3]]:
        penalty += 0.05 + abs(f[1] - f[0]) / 4326.0
    penalty += 0.05 * (int(unstable[at[0.2]]) + int(unstable[at[0.6]]))
    return penalty


Ranges = tuple[tuple[float, float], ...]


def frequency_ranges(params: ModelParams, sigma_mpa: float, patch_mm: float, *, samples: int, seed: int) -> Ranges:
    """``(min, max)`` of each mode, in frequency order, over a study point at ``mu = 0.3``."""
    point = StudyPoint(mu=0.3, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=samples, seed=seed)
    return tuple((m.min, m.max) for m in run_study(params, point).modes)


#: Monte-Carlo unstable-fraction targets of spec section 8: (mu, sigma MPa, patch mm, low, high).
FRACTION_TARGETS = (
    (0.3, 1000.0, 1.5, 0.15, 0.65),
    (0.3, 30.0, 1.5, 1.0, 1.0),
    (0.3, 200.0, 1.5, 0.0, 0.999),
    (0.3, 500.0, 5.0, 0.30, 0.70),
    (0.3, 500.0, 0.4, 0.95, 1.0),
    (0.3, 500.0, 0.05, 1.0, 1.0),
    (0.6, 300.0, 1.5, 0.0, 0.0),
    (0.6, 1000.0, 5.0, 0.0, 0.0),
)


def fraction_penalty(params: ModelParams, *, samples: int, seed: int) -> float:
    """Zero when the unstable fractions of :data:`FRACTION_TARGETS` lie in their acceptance."""
    penalty = 0.0
    for mu, sigma, patch, low, high in FRACTION_TARGETS:
        point = StudyPoint(mu=mu, sigma_pa=sigma * 1e6, patch_m=patch * 1e-3, n_samples=samples, seed=seed)
        f = run_study(params, point).unstable_fraction
        penalty += max(0.0, low - f) + max(0.0, f - high)
    return penalty


def evaluate(
    y: np.ndarray, samples: int = DEFAULT_SAMPLES, seed: int = DEFAULT_SEED, *, fractions: bool = False
) -> Evaluation:
    """Score one search vector (with the unstable-fraction targets folded into the penalty if asked)."""
    try:
        params = params_of(y)
        hom = homogeneous_penalty(params)
        if hom > 0.05:  # far from the homogeneous targets: the ranges mean nothing yet
            return Evaluation(_INFEASIBLE, hom, ())
        ranges = frequency_ranges(params, 1000.0, 1.5, samples=samples, seed=seed)
        if fractions:
            hom += fraction_penalty(params, samples=samples, seed=seed)
    except SquealError:
        return Evaluation(_INFEASIBLE, 1.0, ())
    excess = sum(
        100.0 * (_excess(lo, plo, RANGE_TOLERANCE) + _excess(hi, phi, RANGE_TOLERANCE))
        for (lo, hi), (plo, phi) in zip(ranges, PAPER_RANGES, strict=True)
    )
    return Evaluation(excess, hom, ranges)


def cost(y: np.ndarray, fractions: bool = False) -> float:
    """The objective of the search (picklable for ``workers``)."""
    return evaluate(y, fractions=fractions).cost


def _describe(params: ModelParams) -> str:
    return (
        f"K_d = {params.disc_stiffness_n_per_m:.4g} N/m, J = {params.pad_inertia_kg_m2:.4g} kg m^2, "
        f"h = {params.friction_arm_m * 1e3:.3f} mm, c = {params.pad_offset_m * 1e3:.3f} mm"
    )


def _ranges_text(ranges: Ranges) -> str:
    return ", ".join(f"{lo:.0f}–{hi:.0f}" for lo, hi in ranges) + " Hz"


def main(argv: list[str] | None = None) -> int:
    """Run the search and print the best set and the half-dispersion ranges."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0, help="seed of the differential evolution")
    parser.add_argument("--maxiter", type=int, default=60)
    parser.add_argument("--popsize", type=int, default=20)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--fractions", action="store_true", help="also require the unstable-fraction targets of spec section 8"
    )
    args = parser.parse_args(argv)

    def report(xk: np.ndarray, convergence: float = 0.0) -> None:
        e = evaluate(xk, fractions=args.fractions)
        print(f"best so far: range excess {e.range_excess_pct:.2f} %, other targets {e.homogeneous_penalty:.3g}")
        sys.stdout.flush()

    result = differential_evolution(
        cost,
        BOUNDS,
        args=(args.fractions,),
        popsize=args.popsize,
        maxiter=args.maxiter,
        seed=args.seed,
        init="sobol",
        polish=False,
        tol=1e-8,
        workers=args.workers,
        updating="deferred" if args.workers > 1 else "immediate",
        callback=report,
    )
    best = params_of(result.x)
    e = evaluate(result.x, fractions=args.fractions)
    print(f"\nbest set ({result.nfev} evaluations): {_describe(best)}")
    met = "homogeneous and unstable-fraction" if args.fractions else "homogeneous"
    print(f"penalty of the other targets {e.homogeneous_penalty:.3g} (0: every {met} target met)")
    print(f"range excess beyond ±3 %: {e.range_excess_pct:.2f} percentage points over six ends")
    for t in sigma1000_frequency_targets(best, studies=StudyCache(best)):
        print(f"  {'pass' if t.passed else 'FAIL'}  {t.name}: ours {t.ours}, paper {t.paper}")

    paper = make_params("paper")
    print(f"\npaper preset ({_describe(paper)}); paper's ranges at 1000 MPa, 1.5 mm: {_ranges_text(PAPER_RANGES)}")
    for sigma, patch in DISPERSION_CONDITIONS_MPA_MM:
        r = frequency_ranges(paper, sigma, patch, samples=DEFAULT_SAMPLES, seed=DEFAULT_SEED)
        print(f"  sigma = {sigma:g} MPa, patch {patch:g} mm: {_ranges_text(r)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
