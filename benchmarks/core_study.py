"""Benchmark: one 1000-sample study point at 300 x 200 springs, across patch sizes.

Run: .venv/bin/python benchmarks/core_study.py [--repeat N] [--threads T]

``--threads 1`` times the one-thread path that the service's worker processes run
(``sample_range`` over a chunk); the default is ``run_study``'s default (two threads).

Prints the median wall time of ``run_study`` per patch size, its peak traced
memory, and the speed-up over the plain reference implementation
(``tests/model/reference.py``: per-spring arrays, brute-force active set, a loop
over samples) measured in the same run on a subset of samples.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm

PATCHES_MM = (0.001, 0.005, 0.05, 0.1, 0.2, 0.4, 1.0, 1.5, 2.0, 5.0)
#: The issue-9 target for the worst patch size (ms).
TARGET_MS = 12.0


def _time(fn, repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--reference-samples", type=int, default=20)
    parser.add_argument("--threads", type=int, default=None, help="run_study's threads (default: its default, two)")
    args = parser.parse_args()
    params = sm.make_params("paper")
    print(
        f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, python {platform.python_version()}, "
        f"numpy {np.__version__}"
    )
    print(f"{'patch_mm':>9} {'median_ms':>10} {'peak_MiB':>9}")
    worst = 0.0
    for patch in PATCHES_MM:
        point = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=patch * 1e-3, n_samples=args.samples, seed=1)
        t = _time(lambda point=point: sm.run_study(params, point, threads=args.threads), args.repeat)
        tracemalloc.start()
        sm.run_study(params, point, threads=args.threads)
        peak = tracemalloc.get_traced_memory()[1] / 2**20
        tracemalloc.stop()
        worst = max(worst, t)
        print(f"{patch:9.3f} {t * 1e3:10.2f} {peak:9.1f}")
    print(
        f"worst patch size: {worst * 1e3:.2f} ms per {args.samples}-sample point (target {TARGET_MS:g} ms, "
        f"default threads); threads {args.threads or 'default'}; "
        f"load average {os.getloadavg()[0]:.2f}"
    )

    from tests.model.reference import analyse as reference_analyse

    point = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=args.samples, seed=1)
    fast = _time(lambda: sm.run_study(params, point, threads=args.threads), args.repeat) / args.samples
    rng = np.random.default_rng(0)
    fields = [sm.sample_cell_modulus(params, 500e6, 1.5e-3, rng) for _ in range(args.reference_samples)]
    t0 = time.perf_counter()
    for E in fields:
        reference_analyse(params, E, 0.3)
    slow = (time.perf_counter() - t0) / len(fields)
    print(
        f"reference: {slow * 1e3:.1f} ms per sample; engine: {fast * 1e6:.1f} us per sample; "
        f"speed-up {slow / fast:.0f}x"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
