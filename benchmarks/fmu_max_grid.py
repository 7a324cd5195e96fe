"""Cost of the largest grid the FMUs accept (``fmu.variables.MAX_CELLS``), in the pythonfmu FMUs' unit.

Initialises a homogeneous pad of about ``MAX_CELLS`` cells (``n x n``, ``n = isqrt(MAX_CELLS)``),
takes one 1e-5 s step and prints the times and the process's peak resident memory. The figure
docs/fmu.md quotes ("Grid size").

    .venv/bin/python benchmarks/fmu_max_grid.py
"""

from __future__ import annotations

import math
import resource
import time

from fmu.adapter import SquealUnit
from fmu.variables import MAX_CELLS


def main() -> None:
    n = math.isqrt(MAX_CELLS)
    unit = SquealUnit()
    unit.set("nx", n)
    unit.set("nz", n)
    start = time.perf_counter()
    unit.initialise()
    initialise = time.perf_counter() - start
    start = time.perf_counter()
    unit.step(0.0, 1e-5)
    step = time.perf_counter() - start
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"{n} x {n} = {n * n} cells: initialise {initialise:.2f} s, first step {step * 1e3:.1f} ms, peak {peak:.0f} MB"
    )


if __name__ == "__main__":
    main()
