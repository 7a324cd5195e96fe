"""Cost of one FMU ``doStep`` (target: median <= 2 ms when only ``mu`` changes).

Builds both FMUs into a temporary folder, instantiates each through fmpy in this
process (the paper preset, 300 x 200 springs), and times ``setReal(mu)`` + ``doStep``
(what a master does each communication step) in three cases:

- ``mu changes``: a new friction coefficient every step (a new analysis and a new
  matrix exponential each step);
- ``inputs constant``: the same inputs and step size (cached analysis and exponential);
- ``mu cycles``: 50 friction values visited in turn (the exponential cache hits).

each with both time responses (``response_model``): ``linear`` and the default ``nonlinear``
(the transient of spec section 15 advanced over the step, kink to kink).

Run: ``.venv/bin/python benchmarks/fmu_dostep.py [--steps N]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from fmu.build import build_fmus


def _instance(path: Path, version: int, model: str) -> tuple[object, int]:
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    kw = {
        "guid": md.guid,
        "unzipDirectory": unzipdir,
        "modelIdentifier": md.coSimulation.modelIdentifier,
        "instanceName": f"bench{version}",
    }
    fmu = FMU2Slave(**kw) if version == 2 else FMU3Slave(**kw)
    if version == 2:
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    else:
        fmu.instantiate()
        fmu.enterInitializationMode()
    model_vr = next(v.valueReference for v in md.modelVariables if v.name == "response_model")
    fmu.setString([model_vr], [model])
    fmu.exitInitializationMode()
    mu_vr = next(v.valueReference for v in md.modelVariables if v.name == "mu")
    return fmu, mu_vr


def _time_steps(
    fmu: object, version: int, mu_vr: int, mus: list[float], dt: float, t: float
) -> tuple[list[float], float]:
    """Step times (s) and the FMU's time after them (each step starts where the last one ended)."""
    set_mu = fmu.setReal if version == 2 else fmu.setFloat64  # type: ignore[attr-defined]
    times = []
    for mu in mus:
        start = time.perf_counter()
        set_mu([mu_vr], [mu])
        fmu.doStep(t, dt)  # type: ignore[attr-defined]
        times.append(time.perf_counter() - start)
        t += dt
    return times, t


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per case (default 1000)")
    args = parser.parse_args()
    n, dt = args.steps, 1e-4
    cases = {
        "mu changes": [0.1 + 0.5 * k / n for k in range(n)],
        "inputs constant": [0.3] * n,
        "mu cycles": [0.25 + 0.001 * (k % 50) for k in range(n)],
    }
    with tempfile.TemporaryDirectory() as tmp:
        paths = dict(zip((2, 3), build_fmus(Path(tmp)), strict=True))
        print(f"doStep cost, paper preset (nx x nz = 300 x 200), {n} steps per case, dt = {dt} s")
        print(f"{'FMU':8s} {'response':10s} {'case':16s} {'median_ms':>10s} {'p90_ms':>8s} {'max_ms':>8s}")
        for version, path in paths.items():
            for model in ("linear", "nonlinear"):
                fmu, mu_vr = _instance(path, version, model)
                t = _time_steps(fmu, version, mu_vr, cases["mu cycles"][:100], dt, 0.0)[1]  # warm up
                for case, mus in cases.items():
                    times, t = _time_steps(fmu, version, mu_vr, mus, dt, t)
                    times.sort()
                    median = statistics.median(times) * 1e3
                    p90 = times[int(0.9 * len(times))] * 1e3
                    print(f"FMI {version}.0  {model:10s} {case:16s} {median:10.3f} {p90:8.3f} {times[-1] * 1e3:8.3f}")
                fmu.terminate()  # type: ignore[attr-defined]
                fmu.freeInstance()  # type: ignore[attr-defined]


if __name__ == "__main__":
    main()
