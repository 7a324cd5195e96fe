"""Benchmark: what a transient study sample costs against a modal one (the service's study cost model).

Run: .venv/bin/python benchmarks/transient_study_cost.py [--samples 1000] [--max-ms D ...]

The service bounds a study by samples x cells (``SQUEAL_MAX_STUDY_COST``). A transient study's
sample also runs its transient to its first peak or ``transient_max_ms``; the service counts it
as ``TRANSIENT_CELLS_PER_MS`` cells per millisecond of that maximum
(``service/jobs/specs.py``). This measures both on one thread, in one process: a modal study
point (its seconds per sample per cell) and transient study points of the same samples at each
maximum duration (seconds per sample per millisecond of the maximum), and prints their ratio:
the cells one millisecond of transient is worth, to set against ``TRANSIENT_CELLS_PER_MS``. Point:
``paper`` preset, ``mu = 0.3``, 300 MPa patches of 2 mm (mostly unstable samples, which run longest).
It prints wall and CPU time (``time.process_time``: on one thread, the measure that holds when other
work shares the cores) and the load average before and after. No target: a ratio above the
service's constant means the service under-counts a transient study.

A modal point has a fixed cost (about 4 ms of CPU) besides its cost per sample, so a small
``--samples`` inflates the modal cost per sample and lowers the ratio (at 64 samples it came out
4-5 times lower than at 1000). The default, 1000, is a study point's usual size, where the cap
on a study's cost matters.
"""

from __future__ import annotations

import argparse
import os
import time

import squeal_model as sm
from squeal_model.montecarlo import run_transient_study


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1000)
    ap.add_argument("--max-ms", type=float, nargs="+", default=[10.0, 50.0])
    args = ap.parse_args()
    params = sm.make_params("paper")
    cells = params.nx * params.nz
    point = sm.StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=2e-3, n_samples=args.samples, seed=1)
    run_transient_study(params, sm.StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=2e-3, n_samples=2, seed=9),
                        max_duration_s=1e-3, threads=1)  # fmt: skip  # compile the loop
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    t, c = time.perf_counter(), time.process_time()
    sm.run_study(params, point, threads=1)
    modal = (time.perf_counter() - t) / args.samples
    modal_cpu = (time.process_time() - c) / args.samples
    per_cell, per_cell_cpu = modal / cells, modal_cpu / cells
    print(
        f"modal: {modal * 1e3:.3f} ms a sample, {per_cell * 1e9:.2f} ns a sample-cell ({cells} cells); "
        f"CPU {modal_cpu * 1e3:.3f} ms, {per_cell_cpu * 1e9:.2f} ns"
    )
    for max_ms in args.max_ms:
        t, c = time.perf_counter(), time.process_time()
        r = run_transient_study(params, point, max_duration_s=max_ms * 1e-3, threads=1)
        extra = (time.perf_counter() - t) / args.samples - modal
        extra_cpu = (time.process_time() - c) / args.samples - modal_cpu
        per_ms, per_ms_cpu = extra / max_ms, extra_cpu / max_ms
        print(
            f"transient to {max_ms:g} ms: {extra * 1e3:.2f} ms a sample beyond the modes, {per_ms * 1e3:.3f} ms per "
            f"ms of maximum = {per_ms / per_cell:.3g} cells per ms ({r.to_dict()['transient']['saturated']} of "
            f"{args.samples} saturated); CPU {per_ms_cpu * 1e3:.3f} ms per ms = {per_ms_cpu / per_cell_cpu:.3g} "
            "cells per ms"
        )
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
