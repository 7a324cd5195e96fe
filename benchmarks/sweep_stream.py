"""Benchmark: a 100 001-point friction sweep keeps only what it reports.

Run: .venv/bin/python benchmarks/sweep_stream.py [--step 1e-5]

Sweeps the paper preset from mu = 0.1 to 1.1 (100 001 points at the default step) with mode
tracking and lock-in location, and prints the wall time, the peak resident memory of the
process (imports included) and the memory the sweep result keeps. Targets (issue 9): at most
10 s and 200 MB peak. Exit status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm

TARGET_S = 10.0
TARGET_MB = 200.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--step", type=float, default=1e-5)
    args = parser.parse_args()
    params = sm.make_params("paper")
    mus = sm.mu_grid(0.1, 1.1, args.step)
    before_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t = time.perf_counter()
    result = sm.sweep(params, mus)
    wall = time.perf_counter() - t
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kept_mb = sum(
        v.nbytes for v in (getattr(result, f) for f in result.__dataclass_fields__) if isinstance(v, np.ndarray)
    )
    kept_mb /= 1024**2
    print(f"machine: {platform.platform()}, Python {platform.python_version()}, numpy {np.__version__}")
    print(
        f"points: {len(result)}; lock-in: "
        + ", ".join(f"{w.mu_start:.4f}-{w.mu_end:.4f} ({'+'.join(w.modes)})" for w in result.lock_in)
    )
    print(f"wall: {wall:.2f} s (target <= {TARGET_S:g} s)")
    print(f"peak RSS: {peak_mb:.0f} MB, of which {before_mb:.0f} MB before the sweep (target <= {TARGET_MB:g} MB)")
    print(f"kept by the result: {kept_mb:.1f} MB ({kept_mb * 1024**2 / len(result):.0f} bytes per point)")
    ok = wall <= TARGET_S and peak_mb <= TARGET_MB
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
