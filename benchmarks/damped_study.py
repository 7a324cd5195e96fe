"""Benchmark: a 1000-sample study point with and without damping (spec section 10).

Run: .venv/bin/python benchmarks/damped_study.py [--repeat N] [--samples N]

Times ``run_study`` (``paper`` preset, 300 x 200 springs, ``mu = 0.3``, ``sigma = 500 MPa``,
seed 1, its default two threads) for patches of 0.05, 1.5 and 5 mm, undamped (the 3 x 3
eigenproblem) and with 1 % damping on every DOF (the batched 6 x 6 state-space eigenproblem):
one warm-up call each, then ``--repeat`` calls of each interleaved, so machine noise hits both
alike. Prints the median wall times and the ratio damped / undamped per patch size (target: at
most 2; exit status 1 when missed).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm

PATCHES_MM = (0.05, 1.5, 5.0)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--samples", type=int, default=1000)
    args = parser.parse_args()
    undamped = sm.make_params("paper")
    damped = undamped.replace(disc_damping_ratio=0.01, pad_damping_ratio=0.01, tilt_damping_ratio=0.01)
    print(
        f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    print(f"{'patch_mm':>9} {'undamped_ms':>12} {'damped_ms':>10} {'ratio':>6}")
    worst = 0.0
    for patch in PATCHES_MM:
        point = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=patch * 1e-3, n_samples=args.samples, seed=1)
        times: dict[str, list[float]] = {"undamped": [], "damped": []}
        for params in (undamped, damped):  # warm-up
            sm.run_study(params, point)
        for _ in range(args.repeat):  # interleaved, so machine noise hits both alike
            for name, params in (("undamped", undamped), ("damped", damped)):
                t0 = time.perf_counter()
                sm.run_study(params, point)
                times[name].append(time.perf_counter() - t0)
        t_u, t_d = statistics.median(times["undamped"]), statistics.median(times["damped"])
        worst = max(worst, t_d / t_u)
        print(f"{patch:9.3f} {t_u * 1e3:12.2f} {t_d * 1e3:10.2f} {t_d / t_u:6.2f}")
    print(f"largest ratio damped / undamped: {worst:.2f} (target 2)")
    return 0 if worst <= 2.0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
