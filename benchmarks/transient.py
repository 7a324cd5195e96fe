"""Benchmark: the nonlinear transient (spec section 15) against the reference integrator, and a transient study point.

Run: .venv/bin/python benchmarks/transient.py [--repeat 7] [--samples 1000] [--threads 2] [--skip-reference]
     [--skip-study]

1. A 25 ms transient of the ``paper`` pad at ``mu = 0.3`` at the default output rate, as
   ``squeal transient --mu 0.3 --duration-ms 25`` computes it (equilibrium, modes, the
   exact run, the summary and the branch name), against scipy's DOP853 at rtol 1e-10 on
   the same equations from the same equilibrium (``tests/model/transient_reference.py``),
   in the same process. Start-up (interpreter, imports, loading the compiled loop from
   numba's cache) is timed apart: the first call, and the median of ``--repeat`` calls.
   The issue-24 target: at least 100 times faster than the reference.
2. A 1000-sample transient study point (``mu = 0.3``, sigma 500 MPa, patches 1.5 mm, each
   sample to its first peak or 200 ms) on ``--threads`` threads. Target: 120 s of wall time.

The machine is shared: the load average is printed before and after each part, and the study
CPU time (``time.process_time``, all threads) beside each wall time, and the speed-up in both.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "model"))

T_IMPORT = time.perf_counter()
import squeal_model as sm  # noqa: E402
from squeal_model.montecarlo import run_transient_study  # noqa: E402
from squeal_model.transient import DEFAULT_OUTPUT_RATE_HZ, transient  # noqa: E402

IMPORT_S = time.perf_counter() - T_IMPORT

from transient_reference import reference_transient  # noqa: E402

SPEED_TARGET = 100.0
STUDY_TARGET_S = 120.0


def _load() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3]) if Path("/proc/loadavg").exists() else "n/a"


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--skip-reference", action="store_true")
    parser.add_argument("--skip-study", action="store_true")
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cpus, python {platform.python_version()}, "
        f"numpy {np.__version__}, compiled loop: {_compiled()}"
    )
    params = sm.make_params("paper")
    duration = 0.025
    print(f"imports: {IMPORT_S:.2f} s")
    print(f"load average before: {_load()}")

    t0 = time.perf_counter()
    r = transient(params, mu=0.3, duration_s=duration)
    first = time.perf_counter() - t0
    times, cpu_times = [], []
    for _ in range(args.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        r = transient(params, mu=0.3, duration_s=duration)
        times.append(time.perf_counter() - t0)
        cpu_times.append(time.process_time() - c0)
    ours, ours_cpu = statistics.median(times), statistics.median(cpu_times)
    print(
        f"transient 25 ms at {DEFAULT_OUTPUT_RATE_HZ:g} Hz ({r.t_s.size} samples): first call {first:.3f} s "
        f"(loads the compiled loop), median of {args.repeat} {ours * 1e3:.1f} ms "
        f"(min {min(times) * 1e3:.1f}, max {max(times) * 1e3:.1f}); CPU median {ours_cpu * 1e3:.1f} ms"
    )
    if not args.skip_reference:
        k = sm.column_stiffness(params, sm.homogeneous_field(params))
        t0, c0 = time.perf_counter(), time.process_time()
        eq = sm.analyse(params, mu=0.3)
        q0 = eq.equilibrium.q.copy()
        q0[0] += 1e-9
        ref = reference_transient(params, k, eq.equilibrium.q, q0, r.t_s, mu=0.3)
        reference, reference_cpu = time.perf_counter() - t0, time.process_time() - c0
        until = r.t_s <= r.first_peak_time_s
        error = np.abs(ref[until, 0] - r.q[until, 0]).max() / r.first_peak_disc_displacement_m
        print(
            f"reference DOP853 rtol 1e-10: {reference:.2f} s ({reference_cpu:.2f} s CPU); disc displacement until the "
            f"first peak within {error:.1e}"
        )
        ratio = reference / ours
        print(
            f"speed-up {ratio:.0f}x (target {SPEED_TARGET:.0f}x: {'met' if ratio >= SPEED_TARGET else 'NOT met'}); "
            f"with the first call {reference / first:.0f}x; in CPU time {reference_cpu / ours_cpu:.0f}x"
        )
        print(f"load average after part 1: {_load()}")

    if not args.skip_study:
        point = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=args.samples, seed=1)
        t0, c0 = time.perf_counter(), time.process_time()
        study = run_transient_study(params, point, max_duration_s=0.2, threads=args.threads)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        d = study.to_dict()
        t = d["transient"]
        print(
            f"transient study {args.samples} samples on {args.threads} threads: {wall:.1f} s ({cpu:.1f} s CPU) "
            f"(target {STUDY_TARGET_S:.0f} s: {'met' if wall <= STUDY_TARGET_S else 'NOT met'}); "
            f"unstable {d['unstable']}, audible {t['audible']}, unstable quiet {t['unstable_quiet']}, "
            f"unsaturated {t['unstable_unsaturated']}, stable audible {t['stable_audible']}"
        )
        print(f"load average after part 2: {_load()}")
    return 0


def _compiled() -> bool:
    from squeal_model import _transient_kernel

    return _transient_kernel.COMPILED


if __name__ == "__main__":
    sys.exit(main())
