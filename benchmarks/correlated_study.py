"""Benchmark: one 1000-sample study point with correlated fields at 300 x 200 cells, across l.

Run: .venv/bin/python benchmarks/correlated_study.py [--samples N] [--repeat N] [--marginal M] [--threads N] [--stages]
     [--field-tolerance T] [--no-exact]

Two targets (spec section 11, amendment of 2026-12-18): an exact point takes at most twice
the time of drawing its own normals alone (``floor_s``: the same units' generators and
normals on the same threads, nothing else; ``ratio`` = ``cpu_s / floor_s``, target <= 2; the floors
and ratios in CPU seconds of all threads, as a busy machine stretches wall times unevenly).
Methods that draw fewer normals than there are cells (the sparse circulants of smooth kernels,
Kronecker factors) have almost no such floor; theirs is the normals plus the marginal transform
and column sums of the 60 000 cells, which every method pays (``floor2_s``, ``ratio2``;
docs/model-notes.md). With ``--field-tolerance`` (default 1e-3) a point takes at most 1 s
(``tol_s``; ``cpu_s`` the CPU time of all its threads: on a busy machine the wall time
approaches ``cpu_s / threads`` only when the cores are free), with the
method, the normals and the covariance bound (``bound``) its sampler reports. Exact and
tolerant points and the floors of each ``l`` are timed one after the other in the same run.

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
from squeal_model._threads import study_threads
from squeal_model.correlated import KERNELS, CorrelatedSampler, _redraw_beyond_truncation, unit_generator

LENGTHS_MM = (0.001, 0.01, 0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 1e6)  # 1 um ... 1 km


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


def _normals_alone(sampler: CorrelatedSampler, samples: int, threads: int) -> None:
    """Draw the normals of ``samples`` samples as the sampler does (units, generators, redraws), nothing else."""
    plan = sampler._plan
    spu, npu = plan.samples_per_unit, plan.numbers_per_unit
    units = -(-samples // spu)
    per_draw = max(1, 2_000_000 // npu)

    def work(a: int, b: int) -> None:
        buffer = np.empty((min(per_draw, b - a), npu))
        for u0 in range(a, b, buffer.shape[0]):
            for k in range(min(b, u0 + buffer.shape[0]) - u0):
                rng = unit_generator(1, u0 + k)
                rng.standard_normal(out=buffer[k])
                if sampler._redraws:
                    _redraw_beyond_truncation(rng, buffer[k])

    # the study's chunks of 64 samples, each split between the threads like the sampler's draw
    chunk_units = max(1, 64 // spu)
    with study_threads(threads) as pool:
        for u in range(0, units, chunk_units):
            stop = min(units, u + chunk_units)
            if pool is None:
                work(u, stop)
            else:
                pool.map(lambda a, b, u=u: work(u + a, u + b), stop - u, minimum=1)


def _transform_alone(sampler: CorrelatedSampler, samples: int, threads: int) -> None:
    """The cells' marginal transform and column sums of ``samples`` samples, in the study's chunks on its threads.

    The part every method pays whatever its covariance (one transform per cell): added to the normals' time it
    is the floor of the methods that draw fewer normals than there are cells (docs/model-notes.md).
    """
    p = sampler.params
    chunk = 64
    block = np.random.default_rng(0).standard_normal((chunk, p.nz, p.nx))

    def work(a: int, b: int) -> None:
        g = block[a:b].copy()
        sampler._moduli_of_draws(g).sum(axis=1)

    with study_threads(threads) as pool:
        for s0 in range(0, samples, chunk):
            n = min(chunk, samples - s0)
            if pool is None:
                work(0, n)
            else:
                pool.map(work, n, minimum=1)


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--marginal", default="truncnormal", choices=("truncnormal", "lognormal"))
    parser.add_argument("--kernel", choices=KERNELS, action="append")
    parser.add_argument("--lengths-mm", type=float, nargs="*", default=LENGTHS_MM)
    parser.add_argument("--threads", type=int, default=2, help="run_study's threads (default: two)")
    parser.add_argument("--field-tolerance", type=float, default=1e-3, help="tolerance of the fast points (1e-3)")
    parser.add_argument("--no-exact", action="store_true", help="time only the points with the tolerance")
    parser.add_argument("--stages", action="store_true", help="also print each stage's CPU time per sample")
    args = parser.parse_args()
    params = sm.make_params("paper")
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} CPUs, python {platform.python_version()}, "
        f"numpy {np.__version__}; {args.samples} samples, marginal {args.marginal}, {args.threads} threads; "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, load average {_load()}"
    )
    patch = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=args.samples, seed=1)
    sm.run_study(params, patch)
    print(f"patch 1.5 mm (reference): {_time(lambda: sm.run_study(params, patch), 5)[0] * 1e3:.0f} ms")
    tol = args.field_tolerance
    # compile (or load from numba's cache) the sampler's kernels before anything is timed
    for warm in (("exponential", 1e-4), ("exponential", 1.0)):
        CorrelatedSampler(params, 500e6, *warm, args.marginal, field_tolerance=tol).columns(0, 0, 4)
    print(
        f"{'kernel':>19} {'l_mm':>6} | exact: {'method':>16} {'normals':>8} {'study_s':>7} {'cpu_s':>6} {'floor_s':>7} "
        f"{'floor2_s':>8} {'ratio':>5} {'ratio2':>6} | T={tol:g}: {'method':>16} {'normals':>7} {'bound':>8} "
        f"{'tol_s':>6} {'cpu_s':>6} {'<=1s':>4}"
    )
    worst_ratio = worst_tol = 0.0
    for kernel in args.kernel or KERNELS:
        for l_mm in args.lengths_mm:
            exact = "" if args.no_exact else "-"
            if not args.no_exact:
                sampler = CorrelatedSampler(params, 500e6, kernel, l_mm * 1e-3, args.marginal)
                e = sampler.embedding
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
                # the floors and ratios in CPU time of all threads (a busy machine stretches wall times unevenly)
                _, floor = _time(lambda s=sampler: _normals_alone(s, args.samples, args.threads), args.repeat)
                _, cells = _time(lambda s=sampler: _transform_alone(s, args.samples, args.threads), args.repeat)
                floor2 = floor + cells
                # the floor that applies: the normals alone, or with the cells' transform when fewer than the cells
                judged = cpu / floor if e.numbers_per_sample >= params.nz * params.nx else cpu / floor2
                worst_ratio = max(worst_ratio, judged)
                exact = (
                    f"{e.method:>16} {e.numbers_per_sample:>8} {t:>7.2f} {cpu:>6.2f} {floor:>7.2f} {floor2:>8.2f} "
                    f"{cpu / floor:>5.2f} {cpu / floor2:>6.2f}"
                )
            fast = sm.StudyPoint(
                mu=0.3,
                sigma_pa=500e6,
                kernel=kernel,
                correlation_m=l_mm * 1e-3,
                marginal=args.marginal,
                n_samples=args.samples,
                seed=1,
                field_tolerance=tol,
            )
            t_tol, cpu_tol = _time(lambda point=fast: sm.run_study(params, point, threads=args.threads), args.repeat)
            e_tol = CorrelatedSampler(params, 500e6, kernel, l_mm * 1e-3, args.marginal, field_tolerance=tol).embedding
            worst_tol = max(worst_tol, t_tol)
            print(
                f"{kernel:>19} {l_mm:>6g} | {exact:>78} | {e_tol.method:>16} {e_tol.numbers_per_sample:>7} "
                f"{e_tol.covariance_error:>8.2e} {t_tol:>6.2f} {cpu_tol:>6.2f} {'ok' if t_tol <= 1.0 else 'MISS':>4}",
                flush=True,
            )
            if args.stages:
                stages = _stages(params, kernel, l_mm * 1e-3, args.marginal)
                print(f"{'':>19} stages (one thread, exact): {stages}", flush=True)
    if not args.no_exact:
        print(
            f"worst exact ratio {worst_ratio:.2f} (target <= 2: the point vs drawing its normals alone, "
            "or the normals and the cells' transform for methods with fewer normals than cells)"
        )
    print(f"worst point with T = {tol:g}: {worst_tol:.2f} s (target <= 1 s); load average {_load()}")
    print(f"patch 1.5 mm (reference, again): {_time(lambda: sm.run_study(params, patch), 5)[0] * 1e3:.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
