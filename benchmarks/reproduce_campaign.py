"""Time the full `squeal reproduce` campaign (issue target: at most 15 s on the 2-core machine).

Usage::

    .venv/bin/python benchmarks/reproduce_campaign.py [--samples 1000] [--workers 1] [--repeat 1] [--out DIR]

Runs :func:`squeal_model.paper.reproduce` (about 330 study points at 1000 samples,
the homogeneous sweep, the pressure maps, nine figures with their CSV files and the
report), prints the wall and CPU time of each repetition (with the load average, since
other work on the machine inflates the wall time) and the phases recorded in the
report, and exits with status 1 when the best wall time exceeds the target.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

TARGET_S = 15.0


def _cpu() -> float:
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--out", type=Path, help="output directory (default: a temporary one)")
    args = parser.parse_args()

    t0 = time.perf_counter()
    from squeal_model.paper import reproduce

    import_s = time.perf_counter() - t0
    print(f"machine: {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}")
    print(f"import squeal_model.paper.run: {import_s:.2f} s")
    times = []
    report = None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            out = args.out if args.out is not None else Path(tmp) / f"run{i}"
            load = os.getloadavg()[0]
            c0 = _cpu()
            t = time.perf_counter()
            report = reproduce(out, samples=args.samples, workers=args.workers, progress=False)
            times.append(time.perf_counter() - t)
            cpu = _cpu() - c0
            print(
                f"run {i + 1}: {times[-1]:.2f} s wall, {cpu:.2f} s CPU (samples={args.samples}, "
                f"workers={args.workers}; load average before: {load:.2f})"
            )
        assert report is not None
        text = report.read_text(encoding="utf-8")
    phases = text.split("## Timing\n", 1)[1].split("\n## ", 1)[0].strip()
    print("phases of the last run (from report.md):")
    print(phases)
    summary = text.split("**", 2)[1]
    print(f"targets: {summary}")
    best = min(times)
    verdict = "meets" if best <= TARGET_S else "MISSES"
    print(f"best: {best:.2f} s; {verdict} the {TARGET_S:g} s target")
    return 0 if best <= TARGET_S else 1


if __name__ == "__main__":
    sys.exit(main())
