"""Cost of one FMU ``doStep`` (target: median <= 2 ms when only ``mu`` changes).

Builds both FMUs into a temporary folder, instantiates each through fmpy in this
process (the paper preset, 300 x 200 springs), and times ``setReal(mu)`` + ``doStep``
(what a master does each communication step) in four cases:

- ``mu changes``: a new friction coefficient every step (a new analysis and a new
  matrix exponential each step), dt = 1e-4 s;
- ``inputs constant``: the same inputs and step size (cached analysis and exponential);
- ``mu cycles``: 50 friction values visited in turn (the exponential cache hits);
- ``mu ramps 10us``: a new instance whose master ramps ``mu`` from 0.25 to 0.32 over 50 ms in
  steps of 10 us (issue 25's ramp: a new ``mu`` every step, through the lock-in onset and the
  growth to the first peak; all 5000 steps whatever ``--steps``).

each with both time responses (``response_model``): ``linear`` and the default ``nonlinear``
(the transient of spec section 15 advanced over the step, kink to kink).

With ``--against COMMIT`` the benchmark runs, in fresh processes taking turns, on this tree and
on the ``squeal_model`` and ``fmu`` of COMMIT (``git archive``), ``--rounds`` times each, and
prints each round, the load, and the ratios of the medians: a before/after measured in one run.

Run: ``.venv/bin/python benchmarks/fmu_dostep.py [--steps N] [--model nonlinear] [--against COMMIT]``.
"""

from __future__ import annotations

import argparse
import json
import os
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
RAMP = (0.25, 0.32, 0.05)  # mu from, mu to, over (s)
RAMP_DT = 1e-5


def _instance(path: Path, version: int, model: str) -> tuple[object, int]:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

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


def _close(fmu: object) -> None:
    fmu.terminate()  # type: ignore[attr-defined]
    fmu.freeInstance()  # type: ignore[attr-defined]


def _row(version: int, model: str, case: str, times: list[float]) -> dict[str, Any]:
    times = sorted(times)
    return {
        "fmu": f"FMI {version}.0",
        "model": model,
        "case": case,
        "median_ms": statistics.median(times) * 1e3,
        "p90_ms": times[int(0.9 * len(times))] * 1e3,
        "max_ms": times[-1] * 1e3,
    }


def _measure(n: int, models: list[str], cases: list[str]) -> list[dict[str, Any]]:
    from fmu.build import build_fmus

    dt = 1e-4
    cases_1e4 = {
        "mu changes": [0.1 + 0.5 * k / n for k in range(n)],
        "inputs constant": [0.3] * n,
        "mu cycles": [0.25 + 0.001 * (k % 50) for k in range(n)],
    }
    mu_a, mu_b, t_ramp = RAMP
    ramp_steps = round(t_ramp / RAMP_DT)
    ramp = [mu_a + (mu_b - mu_a) * k / ramp_steps for k in range(ramp_steps)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = dict(zip((2, 3), build_fmus(Path(tmp)), strict=True))
        for version, path in paths.items():
            for model in models:
                fmu, mu_vr = _instance(path, version, model)
                t = _time_steps(fmu, version, mu_vr, cases_1e4["mu cycles"][:100], dt, 0.0)[1]  # warm up
                for case, mus in cases_1e4.items():
                    if case in cases:
                        times, t = _time_steps(fmu, version, mu_vr, mus, dt, t)
                        rows.append(_row(version, model, case, times))
                _close(fmu)
                if "mu ramps 10us" in cases:
                    fmu, mu_vr = _instance(path, version, model)
                    _time_steps(fmu, version, mu_vr, [mu_a] * 3, RAMP_DT, 0.0)  # first-call costs
                    _close(fmu)
                    fmu, mu_vr = _instance(path, version, model)
                    times = _time_steps(fmu, version, mu_vr, ramp, RAMP_DT, 0.0)[0]
                    rows.append(_row(version, model, "mu ramps 10us", times))
                    _close(fmu)
    return rows


def _print(rows: list[dict[str, Any]]) -> None:
    print(f"{'FMU':8s} {'response':10s} {'case':16s} {'median_ms':>10s} {'p90_ms':>8s} {'max_ms':>8s}")
    for r in rows:
        print(
            f"{r['fmu']:8s} {r['model']:10s} {r['case']:16s} {r['median_ms']:10.3f} {r['p90_ms']:8.3f} "
            f"{r['max_ms']:8.3f}"
        )


def _baseline_tree(commit: str, into: Path) -> Path:
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", "--format=tar", commit, "squeal_model", "fmu"],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into


def _child(tree: Path, argv: list[str]) -> list[dict[str, Any]]:
    out = subprocess.run(
        [sys.executable, __file__, *argv, "--tree", str(tree), "--json"], check=True, capture_output=True, text=True
    ).stdout
    rows: list[dict[str, Any]] = json.loads(out.strip().splitlines()[-1])
    return rows


def _compare(commit: str, rounds: int, argv: list[str]) -> None:
    runs: dict[str, list[list[dict[str, Any]]]] = {"this tree": [], commit: []}
    with tempfile.TemporaryDirectory() as tmp:
        base = _baseline_tree(commit, Path(tmp))
        for r in range(rounds):
            for name, tree in (("this tree", ROOT), (commit, base)):
                load = os.getloadavg()[0]
                rows = _child(tree, argv)
                runs[name].append(rows)
                print(f"round {r + 1} {name} (load {load:.1f} before, {os.getloadavg()[0]:.1f} after):")
                _print(rows)
    print(f"median of {rounds} rounds' medians (ms per doStep): this tree, {commit}, ratio")
    for i, row in enumerate(runs["this tree"][0]):
        new = statistics.median(rows[i]["median_ms"] for rows in runs["this tree"])
        old = statistics.median(rows[i]["median_ms"] for rows in runs[commit])
        print(f"{row['fmu']:8s} {row['model']:10s} {row['case']:16s} {new:10.3f} {old:10.3f} {old / new:8.1f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000, help="steps per case (default 1000)")
    parser.add_argument("--model", choices=("linear", "nonlinear"), action="append", help="time response(s) (both)")
    parser.add_argument("--case", action="append", help="case(s) to run (all)")
    parser.add_argument("--against", metavar="COMMIT", help="also run the squeal_model and fmu of COMMIT, taking turns")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of each with --against (default 3)")
    parser.add_argument("--tree", type=Path, default=ROOT, help=argparse.SUPPRESS)
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    models = args.model or ["linear", "nonlinear"]
    cases = args.case or ["mu changes", "inputs constant", "mu cycles", "mu ramps 10us"]
    if args.against:
        argv = ["--steps", str(args.steps), *(f"--model={m}" for m in models), *(f"--case={c}" for c in cases)]
        _compare(args.against, args.rounds, argv)
        return
    sys.path.insert(0, str(args.tree))
    rows = _measure(args.steps, models, cases)
    if args.json:
        print(json.dumps(rows))
        return
    import squeal_model

    print(f"doStep cost, paper preset (nx x nz = 300 x 200), {args.steps} steps per case, dt = 1e-4 s")
    print(
        f"(mu ramps 10us: dt = {RAMP_DT:g} s), core {Path(squeal_model.__file__).parent}, load {os.getloadavg()[0]:.1f}"
    )
    _print(rows)


if __name__ == "__main__":
    main()
