"""Time the full `squeal reproduce` campaign (issue 9 targets: at most 4 s of studies, at most 10 s wall).

Usage::

    .venv/bin/python benchmarks/reproduce_campaign.py [--samples 1000] [--workers 1] [--repeat 1] [--out DIR]

Runs :func:`squeal_model.paper.reproduce` (328 study points at 1000 samples, the
homogeneous sweep, the pressure maps, nine figures in PNG at 300 dpi and PDF with their
CSV files, and the report), prints for each repetition the wall and CPU time, the time
of the studies and the time of the figures (from the report's phases: the figures are
drawn in a second process from before the studies until after them), with the load
average since other work on the machine inflates every wall time, and exits with status
1 when the best run misses either target.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

#: Wall time of the whole campaign, every figure in both formats (s).
TARGET_WALL_S = 10.0
#: Wall time of the Monte-Carlo studies (s).
TARGET_STUDIES_S = 4.0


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
    runs: list[tuple[float, float, float]] = []  # (wall, studies, figures)
    report = None
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            out = args.out if args.out is not None else Path(tmp) / f"run{i}"
            load = os.getloadavg()[0]
            c0 = _cpu()
            t = time.perf_counter()
            report = reproduce(out, samples=args.samples, workers=args.workers, progress=False)
            wall = time.perf_counter() - t
            cpu = _cpu() - c0
            phases = _phases(report.read_text(encoding="utf-8"))
            studies = next(v for k, v in phases.items() if k.startswith("Monte-Carlo studies"))
            figures = next(v for k, v in phases.items() if k.startswith("figures"))
            runs.append((wall, studies, figures))
            print(
                f"run {i + 1}: {wall:.2f} s wall (studies {studies:.2f} s, figures {figures:.2f} s), "
                f"{cpu:.2f} s CPU (samples={args.samples}, workers={args.workers}; load average before: {load:.2f})"
            )
        assert report is not None
        text = report.read_text(encoding="utf-8")
    print("phases of the last run (from report.md):")
    print(text.split("## Timing\n", 1)[1].split("\n## ", 1)[0].strip())
    summary = text.split("**", 2)[1]
    print(f"targets: {summary}")
    best_wall = min(r[0] for r in runs)
    best_studies = min(r[1] for r in runs)
    ok = best_wall <= TARGET_WALL_S and best_studies <= TARGET_STUDIES_S
    print(
        f"best: {best_wall:.2f} s wall (target {TARGET_WALL_S:g} s), {best_studies:.2f} s of studies "
        f"(target {TARGET_STUDIES_S:g} s); {'meets' if ok else 'MISSES'} the targets"
    )
    return 0 if ok else 1


def _phases(report: str) -> dict[str, float]:
    """The timing table of a report: phase name -> seconds."""
    table = report.split("## Timing\n", 1)[1].split("\n## ", 1)[0]
    rows = [line.strip("|").split("|") for line in table.splitlines() if line.startswith("| ") and "---" not in line]
    return {name.strip(): float(value) for name, value in rows if name.strip() != "phase"}


if __name__ == "__main__":
    sys.exit(main())
