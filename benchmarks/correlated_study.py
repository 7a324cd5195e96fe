"""Benchmark: one 1000-sample study point with correlated fields at 300 x 200 cells, across l.

Run: .venv/bin/python benchmarks/correlated_study.py [--samples N] [--repeat N] [--marginal M] [--threads N] [--stages]

For each kernel and correlation length: the exact method chosen
(:class:`squeal_model.correlated.Embedding`), the normals it draws per sample, the
time to plan it (FFT of the embedding / eigen-decompositions, once per point), and
the median wall time of ``run_study`` (fields + statics + modes; its sampler draws
on ``--threads`` threads, by default two) with the CPU time of all
its threads in the same run: on a machine shared with other work the wall time only
approaches CPU time / threads when the cores are free. The target of issue 13 is at
most 1 s per point (wall); the patch path is timed in the same run for comparison.
Prints the date and the load average before and after; ``--stages`` adds each stage's CPU
time per sample on one thread (seeding the units' generators, normals, FFT or matrix
products, transform and column sums): where the time goes.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm
from squeal_model.correlated import KERNELS, CorrelatedSampler

LENGTHS_MM = (0.001, 0.01, 0.1, 1.0, 3.0, 10.0, 30.0, 100.0, 1000.0)


def _time(fn, repeat: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Median wall time and the CPU time (all threads) of that run."""
    runs = []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append((time.perf_counter() - t0, time.process_time() - c0))
    return sorted(runs)[len(runs) // 2]


def _stages(params: sm.ModelParams, kernel: str, length_m: float, marginal: str) -> str:
    """CPU milliseconds per sample of each stage of one thread's draw (a few units): where the time goes."""
    from squeal_model.correlated import _redraw_beyond_truncation, truncated_unit, unit_generator

    sampler = CorrelatedSampler(params, 500e6, kernel, length_m, marginal, threads=1)
    plan = sampler._plan
    spu, npu = plan.samples_per_unit, plan.numbers_per_unit
    units = max(1, min(32 // spu, 4_000_000 // npu))
    w = np.empty((units, npu))
    c0 = time.process_time()
    rngs = [unit_generator(1, u) for u in range(units)]
    c1 = time.process_time()
    for u, rng in enumerate(rngs):
        rng.standard_normal(out=w[u])
    c2 = time.process_time()
    g = plan.fields(w)
    c3 = time.process_time()
    if sampler._redraws:  # independent cells of the truncated normal: redraw beyond +-3, no transform
        for u, rng in enumerate(rngs):
            _redraw_beyond_truncation(rng, w[u])
        g.sum(axis=1)
    elif marginal == "truncnormal":
        truncated_unit(g).sum(axis=1)
    else:
        sampler.modulus(g).sum(axis=1)
    c4 = time.process_time()
    n = units * spu
    ms = [(b - a) / n * 1e3 for a, b in ((c0, c1), (c1, c2), (c2, c3), (c3, c4))]
    return "seed {:.2f} normals {:.2f} fields {:.2f} transform+sums {:.2f} ms".format(*ms)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--marginal", default="truncnormal", choices=("truncnormal", "lognormal"))
    parser.add_argument("--kernel", choices=KERNELS, action="append")
    parser.add_argument("--lengths-mm", type=float, nargs="*", default=LENGTHS_MM)
    parser.add_argument("--threads", type=int, default=None, help="run_study's threads (default: two)")
    parser.add_argument("--stages", action="store_true", help="also print each stage's CPU time per sample")
    args = parser.parse_args()
    params = sm.make_params("paper")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, python {platform.python_version()}, "
        f"numpy {np.__version__}; {args.samples} samples, marginal {args.marginal}; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average {_load()}"
    )
    patch = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=args.samples, seed=1)
    sm.run_study(params, patch)
    print(f"patch 1.5 mm (for comparison): {_time(lambda: sm.run_study(params, patch), 5)[0] * 1e3:.0f} ms")
    print(
        f"{'kernel':>20} {'l_mm':>8} {'method':>17} {'grid':>11} {'normals':>8} {'plan_s':>7} "
        f"{'study_s':>8} {'cpu_s':>6} {'target':>6}"
    )
    worst = 0.0
    for kernel in args.kernel or KERNELS:
        for l_mm in args.lengths_mm:
            t0 = time.perf_counter()
            e = CorrelatedSampler(params, 500e6, kernel, l_mm * 1e-3, args.marginal).embedding
            plan = time.perf_counter() - t0
            point = sm.StudyPoint(
                mu=0.3,
                sigma_pa=500e6,
                kernel=kernel,
                correlation_m=l_mm * 1e-3,
                marginal=args.marginal,
                n_samples=args.samples,
                seed=1,
            )
            t, cpu = _time(lambda point=point: sm.run_study(params, point, threads=args.threads), args.repeat)
            worst = max(worst, t)
            grid = f"{e.shape[0]}x{e.shape[1]}"
            ok = "ok" if t <= 1.0 else "MISS"
            print(
                f"{kernel:>20} {l_mm:>8g} {e.method:>17} {grid:>11} {e.numbers_per_sample:>8} {plan:>7.2f} "
                f"{t:>8.2f} {cpu:>6.2f} {ok:>6}",
                flush=True,
            )
            if args.stages:
                stages = _stages(params, kernel, l_mm * 1e-3, args.marginal)
                print(f"{'':>20} stages (one thread): {stages}", flush=True)
    print(f"worst {worst:.2f} s (target <= 1 s per 1000-sample point); load average {_load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
