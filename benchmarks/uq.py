"""Benchmark: the uncertainty-propagation model function (issue 22, spec section 16).

Times ``UQModel.evaluate`` on ``--samples`` (default 10 000) input rows, uniform tolerances on
``mu`` (0.25-0.35), the first support stiffness and the Young modulus (+-10 %): a homogeneous pad,
then a 300 MPa patch field of ``--patch-mm`` per sample, against a ``run_study`` point of as many
samples (``mu = 0.3``, same field) in the same run; best of ``--rounds`` rounds each. Also one whole
``run_uq`` Monte-Carlo run (draws, model, quantiles), once. Targets: the homogeneous model function
at most 2 s on two cores; with the field at most 1.5 times the study point. Prints the load average
before and after.

    nice .venv/bin/python benchmarks/uq.py [--rounds 3] [--samples 10000] [--patch-mm 1.5] [--threads 2]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np

from squeal_model import StudyPoint, make_params, run_study
from squeal_model.uq import UQModel, run_uq

TOLERANCES = {
    "mu": {"dist": "uniform", "low": 0.25, "high": 0.35},
    "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 230.4e3, "high": 281.6e3},
    "young_modulus_pa": {"dist": "uniform", "low": 2.7e9, "high": 3.3e9},
}


def best(fn: Callable[[], object], rounds: int) -> float:
    times = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--patch-mm", type=float, default=1.5)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    n = args.samples
    print(f"load before: {os.getloadavg()}")

    homogeneous = UQModel({"inputs": TOLERANCES}, seed=1, threads=args.threads)
    X = homogeneous.transform(np.random.default_rng(0).random((n, 3)))
    t_h = best(lambda: homogeneous.evaluate(X), args.rounds)
    t_run = best(lambda: run_uq({"inputs": TOLERANCES}, method="mc", samples=n, seed=1, threads=args.threads), 1)
    print(
        f"homogeneous pad, 3 uncertain scalars, {n} samples: model function {t_h:.3f} s (target <= 2 s); "
        f"whole mc run (draws, quantiles, model) {t_run:.3f} s"
    )

    field = {"sigma_mpa": 300.0, "patch_mm": args.patch_mm}
    patched = UQModel({"inputs": TOLERANCES, "field": field}, seed=1, threads=args.threads)
    t_f = best(lambda: patched.evaluate(X), args.rounds)
    params = make_params("paper")
    point = StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=args.patch_mm * 1e-3, n_samples=n, seed=1)
    t_s = best(lambda: run_study(params, point, threads=args.threads), args.rounds)
    print(
        f"patch field {args.patch_mm} mm per sample: model function {t_f:.3f} s; "
        f"{n}-sample study point {t_s:.3f} s; ratio {t_f / t_s:.2f} (target <= 1.5)"
    )
    print(f"load after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
