"""Figures and numbers of docs/uq.md: the probability of squeal of the ``paper`` pad over its design tolerances.

Run: .venv/bin/python scripts/uq_tolerances.py --out docs/figures/uq [--samples 4000] [--sobol 1000] [--subset 2000]

1. ``mc``: P(unstable) with every tolerance and a patch field (sigma 300 MPa, 1.5 mm patches), Monte-Carlo.
2. ``sobol``: first-order and total Sobol' indices of the largest growth rate over the same inputs (the
   field one group), bootstrap 95 % intervals.
3. ``subset``: P(unstable) of a design tuned to be stable (friction material mu ~ N(0.20, 0.015), the
   same stiffness tolerances, no chamfer, undamped, homogeneous pad), subset simulation, and plain
   Monte-Carlo over 25 times ``--samples`` as a check.

Writes each run's figures (PNG 300 dpi + PDF) and result.json (not the runs' CSV nor report.md) in a
sub-folder of ``--out``, and ``summary.json``; every number comes from ``squeal_model.uq``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from squeal_model.uq import run_uq
from squeal_model.uq_report import write_report

K = 256e3
TOLERANCES: dict[str, Any] = {
    "mu": {"dist": "uniform", "low": 0.25, "high": 0.35},
    "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 0.9 * K, "high": 1.1 * K},
    "support_stiffness_2_n_per_m": {"dist": "uniform", "low": 0.9 * K, "high": 1.1 * K},
    "young_modulus_pa": {"dist": "uniform", "low": 2.7e9, "high": 3.3e9},
    "disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "pad_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "tilt_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
    "chamfer_leading_m": {"dist": "uniform", "low": 0.0, "high": 2e-3},
}
FIELD = {"sigma_mpa": 300.0, "patch_mm": 1.5}
# no chamfer (a leading chamfer of 0-2 mm alone makes 22 % of mu ~ N(0.20, 0.02) pads unstable) and
# no damping (unequal small ratios destabilise, spec section 10): friction held tighter
STABLE_DESIGN: dict[str, Any] = {
    "mu": {"dist": "normal", "mean": 0.20, "std": 0.015},
    "support_stiffness_1_n_per_m": TOLERANCES["support_stiffness_1_n_per_m"],
    "support_stiffness_2_n_per_m": TOLERANCES["support_stiffness_2_n_per_m"],
    "young_modulus_pa": TOLERANCES["young_modulus_pa"],
}


def main() -> None:
    """Run the three studies and write their reports."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--samples", type=int, default=4000, help="Monte-Carlo samples of the probability")
    ap.add_argument("--sobol", type=int, default=1000, help="base samples of the Sobol' indices")
    ap.add_argument("--subset", type=int, default=2000, help="samples per level of the subset simulation")
    ap.add_argument("--seed", type=int, default=2026)
    args = ap.parse_args()
    runs = {
        "probability": ({"inputs": TOLERANCES, "field": FIELD}, "mc", args.samples),
        "sobol": (
            {"inputs": TOLERANCES, "field": FIELD, "quantity": "max_growth_rate", "threshold": 1.0},
            "sobol",
            args.sobol,
        ),
        "rare": ({"inputs": STABLE_DESIGN}, "subset", args.subset),
        "rare_mc": ({"inputs": STABLE_DESIGN}, "mc", 25 * args.samples),
    }
    summary: dict[str, Any] = {}
    for name, (spec, method, n) in runs.items():
        t = time.perf_counter()
        result = run_uq(spec, method=method, samples=n, seed=args.seed)
        seconds = time.perf_counter() - t
        write_report(args.out / name, result, spec)
        # the runs themselves and the Markdown report are not for the docs site (docs/uq.md has the numbers)
        (args.out / name / "samples.csv").unlink(missing_ok=True)
        (args.out / name / "report.md").unlink(missing_ok=True)
        d = result.to_dict()
        d.pop("convergence")
        summary[name] = {"spec": spec, "result": d, "seconds": round(seconds, 2)}
        print(
            f"{name}: {method} P = {d['probability']:.4g} [{d['interval'][0]:.4g}, {d['interval'][1]:.4g}], "
            f"{d['model_evaluations']} runs, {seconds:.1f} s"
        )
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
