"""Cost of one native-FMU ``doStep`` (target: median <= 20 us), against the pythonfmu FMU in the same run.

Builds the pythonfmu FMI 2.0 FMU and the native (C) FMI 2.0 and FMI 3.0 FMUs into a temporary
folder, instantiates each through fmpy in this process (paper preset, 300 x 200 springs) and
times the ``doStep`` call alone (``setReal``/``setFloat64`` is timed separately), dt = 10 us,
in three cases, every FMU in one run so the ratios are measured on the same machine state:

- ``nonlinear, mu constant``: the default ``response_model = nonlinear`` (the transient of spec
  section 15 advanced over the step, kink to kink) at ``mu = 0.3`` from a 1e-9 m perturbation,
  every FMU over the same ``--steps`` steps (50 ms by default: the growth, then the contact's
  chatter, with the steps that meet a new linear piece and build its modes);
- ``nonlinear, mu changes``: the same with a new ``mu`` every step, 0.25 to 0.32 over the
  ``--steps`` steps on every FMU (a new equilibrium and eigen-analysis each step, and every linear
  piece the run meets is new: inside the lock-in window the contact front crosses several columns
  per step, each a new piece whose modes are computed);
- ``linear, mu changes``: ``response_model = linear``, a new ``mu`` every step (0.1 to 0.6:
  a new equilibrium, eigen-analysis and matrix exponential each step).

fmpy's ctypes call overhead (a few microseconds) is part of every number.

Run: ``.venv/bin/python benchmarks/fmu_native_dostep.py [--steps N] [--python-steps M]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmu.build import FMI2_NAME, build_fmus
from fmu.native.build import build_native_fmus

DT = 1e-5


def _instance(path: Path, version: int, model: str) -> tuple[Any, int]:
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
    refs = {v.name: v.valueReference for v in md.modelVariables}
    fmu.setString([refs["response_model"]], [model])
    set_real = fmu.setReal if version == 2 else fmu.setFloat64
    set_real([refs["initial_disc_displacement_m"]], [1e-9])
    set_real([refs["mu"]], [0.3])
    fmu.exitInitializationMode()
    return fmu, refs["mu"]


def _time(fmu: Any, version: int, mu_vr: int, mus: list[float], t: float) -> tuple[list[float], list[float]]:
    set_mu = fmu.setReal if version == 2 else fmu.setFloat64
    sets, steps = [], []
    for mu in mus:
        start = time.perf_counter()
        set_mu([mu_vr], [mu])
        mid = time.perf_counter()
        fmu.doStep(t, DT)
        steps.append(time.perf_counter() - mid)
        sets.append(mid - start)
        t += DT
    return sets, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="native steps per case (default 5000)")
    parser.add_argument("--python-steps", type=int, default=300, help="pythonfmu steps, linear case (default 300)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        python2 = build_fmus(out)[0]
        assert python2.name == FMI2_NAME
        native2, native3 = build_native_fmus(out, windows=False)
        fmus = [
            ("pythonfmu FMI 2.0", python2, 2, args.python_steps),
            ("native FMI 2.0", native2, 2, args.steps),
            ("native FMI 3.0", native3, 3, args.steps),
        ]
        # (case, response_model, mu of step k of n, whether the pythonfmu FMU runs as many steps as the native)
        cases: list[tuple[str, str, Callable[[int, int], float], bool]] = [
            ("nonlinear, mu constant", "nonlinear", lambda k, n: 0.3, True),
            ("nonlinear, mu changes", "nonlinear", lambda k, n: 0.25 + 0.07 * k / n, True),
            ("linear, mu changes", "linear", lambda k, n: 0.1 + 0.5 * k / n, False),
        ]
        print(f"doStep of {DT * 1e6:g} us, paper preset (nx x nz = 300 x 200); load {os.getloadavg()[0]:.1f}")
        print(f"{'case':24s} {'FMU':20s} {'steps':>6s} {'doStep median_us':>17s} {'p90_us':>8s} {'set_us':>7s}")
        medians: dict[tuple[str, str], float] = {}
        for case, model, mu_of, same in cases:
            for label, path, version, n in fmus:
                n = args.steps if same else n  # the same time span: growth, then the contact's chatter
                fmu, mu_vr = _instance(path, version, model)
                warm = min(n, 50)
                _time(fmu, version, mu_vr, [mu_of(0, n)] * warm, 0.0)  # warm up (caches, numba)
                sets, steps = _time(fmu, version, mu_vr, [mu_of(k, n) for k in range(n)], warm * DT)
                steps.sort()
                medians[case, label] = statistics.median(steps) * 1e6
                p90 = steps[int(0.9 * len(steps))] * 1e6
                set_us = statistics.median(sets) * 1e6
                print(f"{case:24s} {label:20s} {n:6d} {medians[case, label]:17.1f} {p90:8.1f} {set_us:7.1f}")
                fmu.terminate()
                fmu.freeInstance()
        for case, *_ in cases:
            ratio = medians[case, "pythonfmu FMI 2.0"] / medians[case, "native FMI 2.0"]
            print(f"{case}: pythonfmu / native FMI 2.0 doStep median {ratio:.0f}x")
        print(f"load at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
