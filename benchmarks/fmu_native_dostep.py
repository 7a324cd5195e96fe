"""Cost of one native-FMU ``doStep`` when only ``mu`` changes (target: median <= 20 us), against pythonfmu.

Builds the pythonfmu FMI 2.0 FMU and the native (C) FMI 2.0 and FMI 3.0 FMUs into a temporary
folder, instantiates each through fmpy in this process (paper preset, 300 x 200 springs) and
times the ``doStep`` call alone after setting a new friction coefficient each step (a new
equilibrium, eigen-analysis and matrix exponential every step), in one run so the ratio is
measured on the same machine state. ``setReal``/``setFloat64`` is timed separately. The
pythonfmu FMU runs with ``response_model = linear``, the native FMUs' response (they have no
nonlinear transient yet). fmpy's
ctypes call overhead (a few microseconds) is part of every number.

Run: ``.venv/bin/python benchmarks/fmu_native_dostep.py [--steps N] [--python-steps M]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmu.build import FMI2_NAME, build_fmus
from fmu.native.build import build_native_fmus


def _instance(path: Path, version: int) -> tuple[Any, int]:
    md = read_model_description(str(path))
    kw = {
        "guid": md.guid,
        "unzipDirectory": extract(str(path)),
        "modelIdentifier": md.coSimulation.modelIdentifier,
        "instanceName": f"bench{version}",
    }
    fmu: Any = FMU2Slave(**kw) if version == 2 else FMU3Slave(**kw)
    fmu.instantiate()
    if version == 2:
        fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    model = [v.valueReference for v in md.modelVariables if v.name == "response_model"]
    if model:  # the pythonfmu FMUs: the linearised response, the native FMUs' only one so far
        fmu.setString(model, ["linear"])
    fmu.exitInitializationMode()
    mu_vr = next(v.valueReference for v in md.modelVariables if v.name == "mu")
    return fmu, mu_vr


def _time(fmu: Any, version: int, mu_vr: int, n: int, dt: float) -> tuple[list[float], list[float]]:
    set_mu = fmu.setReal if version == 2 else fmu.setFloat64
    sets, steps, t = [], [], 0.0
    for k in range(n):
        mu = 0.1 + 0.5 * k / n  # a new value every step, through the lock-in window
        start = time.perf_counter()
        set_mu([mu_vr], [mu])
        mid = time.perf_counter()
        fmu.doStep(t, dt)
        steps.append(time.perf_counter() - mid)
        sets.append(mid - start)
        t += dt
    return sets, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="native steps (default 5000)")
    parser.add_argument("--python-steps", type=int, default=300, help="pythonfmu steps (default 300)")
    args = parser.parse_args()
    dt = 1e-5
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        python2 = build_fmus(out)[0]
        assert python2.name == FMI2_NAME
        native2, native3 = build_native_fmus(out, windows=False)
        runs = [
            ("pythonfmu FMI 2.0", python2, 2, args.python_steps),
            ("native FMI 2.0", native2, 2, args.steps),
            ("native FMI 3.0", native3, 3, args.steps),
        ]
        print(f"doStep with only mu changing, paper preset (nx x nz = 300 x 200), dt = {dt} s")
        print(f"{'FMU':20s} {'steps':>6s} {'doStep median_us':>17s} {'p90_us':>8s} {'set_us':>7s}")
        medians = {}
        for label, path, version, n in runs:
            fmu, mu_vr = _instance(path, version)
            _time(fmu, version, mu_vr, min(n, 50), dt)  # warm up
            sets, steps = _time(fmu, version, mu_vr, n, dt)
            steps.sort()
            medians[label] = statistics.median(steps) * 1e6
            p90 = steps[int(0.9 * len(steps))] * 1e6
            print(f"{label:20s} {n:6d} {medians[label]:17.1f} {p90:8.1f} {statistics.median(sets) * 1e6:7.1f}")
            fmu.terminate()
            fmu.freeInstance()
        ratio = medians["pythonfmu FMI 2.0"] / medians["native FMI 2.0"]
        print(f"pythonfmu / native FMI 2.0 doStep median: {ratio:.0f}x")


if __name__ == "__main__":
    main()
