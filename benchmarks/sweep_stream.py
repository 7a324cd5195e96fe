"""Benchmark: a 100 001-point friction sweep keeps only what it reports.

Run: .venv/bin/python benchmarks/sweep_stream.py [--step 1e-5] [--against COMMIT [--rounds 3]]

Sweeps the paper preset from mu = 0.1 to 1.1 (100 001 points at the default step) with mode
tracking and lock-in location, and prints the wall time, the peak resident memory of the
process (imports included) and the memory the sweep result keeps. It also times a coarse sweep
(0.05 to 1, step 0.01: 96 points), where the lock-in lattice of spec section 14 (every multiple
of 1e-4) costs most. Targets (issue 9): at most 10 s and 200 MB peak for the long sweep. Exit
status 1 when a target is missed.

With ``--against COMMIT`` the benchmark runs, in fresh processes taking turns, on this tree and
on the ``squeal_model`` of COMMIT (``git archive``), ``--rounds`` times each, and prints each
round and the ratios of the medians: a before/after measured in one run on one machine.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 10.0
TARGET_MB = 200.0


def _measure(step: float) -> dict[str, Any]:
    import numpy as np

    import squeal_model as sm

    params = sm.make_params("paper")
    mus = sm.mu_grid(0.1, 1.1, step)
    before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t, cpu = time.perf_counter(), time.process_time()
    result = sm.sweep(params, mus)
    wall, cpu = time.perf_counter() - t, time.process_time() - cpu
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kept = sum(v.nbytes for v in (getattr(result, f) for f in result.__dataclass_fields__) if isinstance(v, np.ndarray))
    t, coarse_cpu = time.perf_counter(), time.process_time()
    coarse = sm.sweep(params, sm.mu_grid(0.05, 1.0, 0.01))
    coarse_wall, coarse_cpu = time.perf_counter() - t, time.process_time() - coarse_cpu
    return {
        "machine": f"{platform.platform()}, Python {platform.python_version()}, numpy {np.__version__}",
        "points": len(result),
        "lock_in": ", ".join(f"{w.mu_start:.4f}-{w.mu_end:.4f} ({'+'.join(w.modes)})" for w in result.lock_in),
        "wall_s": wall,
        "cpu_s": cpu,
        "peak_mb": peak_mb,
        "before_mb": before_mb,
        "kept_mb": kept / 1024**2,
        "bytes_per_point": kept / len(result),
        "coarse_points": len(coarse),
        "coarse_wall_s": coarse_wall,
        "coarse_cpu_s": coarse_cpu,
    }


def _report(m: dict[str, Any]) -> bool:
    wall, peak = float(m["wall_s"]), float(m["peak_mb"])
    print(f"machine: {m['machine']}")
    print(f"points: {m['points']}; lock-in: {m['lock_in']}")
    print(f"wall: {wall:.2f} s (target <= {TARGET_S:g} s), CPU {m['cpu_s']:.2f} s")
    print(f"peak RSS: {peak:.0f} MB, of which {m['before_mb']:.0f} MB before the sweep (target <= {TARGET_MB:g} MB)")
    print(f"kept by the result: {m['kept_mb']:.1f} MB ({m['bytes_per_point']:.0f} bytes per point)")
    print(f"coarse sweep ({m['coarse_points']} points, 0.05 to 1 step 0.01): {m['coarse_wall_s']:.3f} s")
    return wall <= TARGET_S and peak <= TARGET_MB


def _baseline_tree(commit: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", commit, "squeal_model"], check=True, capture_output=True
    ).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def _child(tree: Path, step: float) -> dict[str, Any]:
    out = subprocess.run(
        [sys.executable, __file__, "--step", repr(step), "--tree", str(tree), "--json"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def _compare(commit: str, rounds: int, step: float) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        base = _baseline_tree(commit, Path(tmp))
        runs: dict[str, list[dict[str, Any]]] = {"this tree": [], commit: []}
        for r in range(rounds):
            for name, tree in (("this tree", ROOT), (commit, base)):
                m = _child(tree, step)
                runs[name].append(m)
                print(
                    f"round {r + 1} {name}: {m['wall_s']:.2f} s (CPU {m['cpu_s']:.2f} s), peak {m['peak_mb']:.0f} MB, "
                    f"coarse {m['coarse_wall_s']:.3f} s; lock-in {m['lock_in']}"
                )
    med = {
        k: {
            q: statistics.median(float(m[q]) for m in v)
            for q in ("wall_s", "cpu_s", "peak_mb", "coarse_wall_s", "coarse_cpu_s")
        }
        for k, v in runs.items()
    }
    new, old = med["this tree"], med[commit]
    ratio, coarse_ratio = new["wall_s"] / old["wall_s"], new["coarse_wall_s"] / old["coarse_wall_s"]
    print(f"median wall: this tree {new['wall_s']:.2f} s, {commit} {old['wall_s']:.2f} s: ratio {ratio:.2f}")
    cpu_ratio = new["cpu_s"] / old["cpu_s"]
    print(f"median CPU: this tree {new['cpu_s']:.2f} s, {commit} {old['cpu_s']:.2f} s: ratio {cpu_ratio:.2f}")
    print(f"median peak RSS: this tree {new['peak_mb']:.0f} MB, {commit} {old['peak_mb']:.0f} MB")
    print(
        f"median coarse sweep: this tree {new['coarse_wall_s']:.3f} s, {commit} {old['coarse_wall_s']:.3f} s: "
        f"ratio {coarse_ratio:.1f} (CPU {new['coarse_cpu_s']:.3f} s, {old['coarse_cpu_s']:.3f} s)"
    )
    ok = new["wall_s"] <= TARGET_S and new["peak_mb"] <= TARGET_MB
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--step", type=float, default=1e-5)
    parser.add_argument("--against", metavar="COMMIT", help="also run the squeal_model of COMMIT, taking turns")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of each with --against (default 3)")
    parser.add_argument("--tree", type=Path, default=ROOT, help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.against:
        return _compare(args.against, args.rounds, args.step)
    sys.path.insert(0, str(args.tree))
    m = _measure(args.step)
    if args.json:
        print(json.dumps(m))
        return 0
    ok = _report(m)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
