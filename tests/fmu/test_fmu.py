"""The FMI 2.0 and FMI 3.0 co-simulation FMUs against the library (marker ``fmu``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime, fmi2Terminated
from fmpy.validation import validate_fmu

from fmu.variables import ALL_OUTPUTS, DEFAULT_EXPERIMENT, FMI3_ARRAYS, OUTPUTS, UNIT_DEFINITIONS, VARIABLES
from squeal_model import (
    analyse,
    column_stiffness,
    make_params,
    mu_grid,
    sample_cell_modulus,
    sweep,
)

from .conftest import Driver

pytestmark = pytest.mark.fmu

PAPER = make_params("paper")
REAL_OUTPUTS = [v.name for v in OUTPUTS if v.kind == "Real" and not v.name.endswith(("_m", "_rad"))]
REAL_OUTPUTS += ["normal_force_n", "contact_length_m"]
REAL_OUTPUTS = sorted(set(REAL_OUTPUTS))
RESPONSE = ("disc_displacement_m", "pad_displacement_m", "pad_rotation_rad")


def expected_outputs(params: Any, mu: float, modulus_pa: np.ndarray | None = None) -> dict[str, float | bool]:
    """The FMU's analysis outputs computed with the library (squeal analyse)."""
    a = analyse(params, mu=mu, modulus_pa=modulus_pa)
    out: dict[str, float | bool] = {}
    for k, m in enumerate(a.modes, start=1):
        out[f"mode{k}_frequency_hz"] = m.frequency_hz
        out[f"mode{k}_growth_rate_per_s"] = m.growth_rate_per_s
        out[f"mode{k}_damping_ratio"] = m.damping_ratio
    unstable = [m for m in a.modes if m.unstable]
    out["unstable"] = a.unstable
    out["max_growth_rate_per_s"] = max(m.growth_rate_per_s for m in a.modes)
    out["unstable_frequency_hz"] = max(unstable, key=lambda m: m.growth_rate_per_s).frequency_hz if unstable else 0.0
    out["normal_force_n"] = a.equilibrium.normal_force_n
    out["contact_length_m"] = a.equilibrium.contact_length_m
    out["max_pressure_pa"] = a.equilibrium.max_pressure_pa
    return out


def assert_matches(got: dict[str, Any], want: dict[str, Any], where: str) -> None:
    for name, value in want.items():
        if isinstance(value, bool):
            assert bool(got[name]) is value, f"{where}: {name}"
        else:
            # growth rates and damping ratios are 0 up to round-off outside lock-in: scale by |s|
            atol = 1e-9 * 2 * np.pi * 1e4 if "growth" in name else (1e-12 if "damping" in name else 0.0)
            np.testing.assert_allclose(got[name], value, rtol=1e-9, atol=atol, err_msg=f"{where}: {name}")


# -- model description ----------------------------------------------------------------------------
@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_validate_fmu_reports_no_problem(fmu_paths: dict[int, Path], v: int) -> None:
    assert validate_fmu(str(fmu_paths[v])) == []


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_every_variable_is_exposed_with_its_description(fmu_paths: dict[int, Path], v: int) -> None:
    md = read_model_description(str(fmu_paths[v]))
    assert md.fmiVersion == f"{v}.0"
    by_name = {mv.name: mv for mv in md.modelVariables}
    for spec in VARIABLES:
        mv = by_name[spec.name]
        assert mv.causality == ("structuralParameter" if v == 3 and spec.name in ("nx", "nz") else spec.causality)
        assert mv.description == spec.description
    for name in PAPER.names():
        if name != "support_displacement_m":
            assert float(by_name[name].start) == pytest.approx(getattr(PAPER, name)), name
    assert by_name["support_displacement_m"].causality == "input"


def test_fmi3_field_start_is_whole_and_arrays_round_trip(fmu_paths: dict[int, Path], unzipped: dict[int, Path]) -> None:
    md = read_model_description(str(fmu_paths[3]))
    field = next(mv for mv in md.modelVariables if mv.name == "cell_young_modulus_pa")
    start = np.array(field.start.split(), dtype=float)
    assert start.size == PAPER.nz * PAPER.nx  # pythonfmu3 alone would cut this to one character
    assert np.all(start == PAPER.young_modulus_pa)

    E = sample_cell_modulus(PAPER, 500e6, 2e-3, np.random.default_rng(3))
    d = Driver(3, unzipped[3], name="arrays")
    try:
        d.setup()
        d.set("cell_young_modulus_pa", E.ravel())
        got = np.array(d.get("cell_young_modulus_pa", n=E.size))
        np.testing.assert_array_equal(got, E.ravel())
        d.set("mu", 0.3)
        d.fmu.exitInitializationMode()
        np.testing.assert_array_equal(np.array(d.get("cell_young_modulus_pa", n=E.size)), E.ravel())
        assert d.get("young_modulus_pa") == pytest.approx(E.mean(), rel=1e-12)  # E0 reads as the field's mean
        columns = np.array(d.get("column_stiffness_n_per_m", n=PAPER.nx))
        np.testing.assert_allclose(columns, column_stiffness(PAPER, E), rtol=1e-12)
        params = PAPER.replace(young_modulus_pa=float(E.mean()))
        assert_matches({n: d.get(n) for n in [*REAL_OUTPUTS, "unstable"]}, expected_outputs(params, 0.3, E), "field")
    finally:
        d.close()


# -- simulation with a friction ramp --------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_sweep() -> Any:
    return sweep(PAPER, mu_grid(0.1, 0.6, 0.01))


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_mu_ramp_matches_library_and_lock_in_window(fmu_paths: dict[int, Path], v: int, paper_sweep: Any) -> None:
    signal = np.array([(0.0, 0.1), (1.0, 0.6)], dtype=[("time", float), ("mu", float)])
    names = ["mu", *REAL_OUTPUTS, "unstable", *RESPONSE]
    result = simulate_fmu(str(fmu_paths[v]), stop_time=1.0, output_interval=0.004, input=signal, output=names)
    mus = result["mu"]
    assert mus[0] == pytest.approx(0.1) and mus[-1] == pytest.approx(0.6, abs=0.003)
    for row in result:
        assert_matches({n: row[n] for n in names}, expected_outputs(PAPER, float(row["mu"])), f"mu = {row['mu']}")

    (window,) = paper_sweep.lock_in  # the paper preset has one lock-in window in 0.1..0.6
    precision = 1e-4
    inside = (mus > window.mu_start + precision) & (mus < window.mu_end - precision)
    outside = (mus < window.mu_start - precision) | (mus > window.mu_end + precision)
    unstable = result["unstable"].astype(bool)
    assert inside.sum() >= 5
    assert unstable[inside].all() and not unstable[outside].any()
    switches = np.flatnonzero(np.diff(unstable.astype(int)))
    assert len(switches) == 2, "unstable switches on once and off once along the ramp"
    on, off = switches + 1
    assert mus[on - 1] <= window.mu_start + precision and mus[on] >= window.mu_start - precision
    assert mus[off - 1] <= window.mu_end + precision and mus[off] >= window.mu_end - precision


def _envelope_growth(version: int, path: Path, mu: float) -> tuple[float, float]:
    """Measured growth rate of the disc vibration envelope and the FMU's predicted rate (1/s)."""
    dt, t_end = 1.3e-5, 0.03
    result = simulate_fmu(
        str(path),
        stop_time=t_end,
        output_interval=dt,
        start_values={"mu": mu, "response_model": "linear"},
        output=["disc_displacement_m", "max_growth_rate_per_s"],
    )
    t, y = result["time"], np.abs(result["disc_displacement_m"])
    windows = [(0.018, 0.021), (0.027, 0.030)]
    env = [y[(t >= a) & (t < b)].max() for a, b in windows]
    centre = [0.5 * (a + b) for a, b in windows]
    measured = float(np.log(env[1] / env[0]) / (centre[1] - centre[0]))
    return measured, float(result["max_growth_rate_per_s"][-1])


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_time_response_grows_at_predicted_rate_only_in_lock_in(
    fmu_paths: dict[int, Path], v: int, paper_sweep: Any
) -> None:
    (window,) = paper_sweep.lock_in
    mu = 0.5 * (window.mu_start + window.mu_end)
    measured, predicted = _envelope_growth(v, fmu_paths[v], mu)
    a = analyse(PAPER, mu=mu)
    assert a.unstable and predicted == pytest.approx(max(m.growth_rate_per_s for m in a.modes), rel=1e-9)
    assert predicted > 100
    assert measured == pytest.approx(predicted, rel=0.03)
    for mu in (window.mu_start - 0.08, window.mu_end + 0.15):
        measured, predicted = _envelope_growth(v, fmu_paths[v], mu)
        assert abs(predicted) < 1e-3
        assert abs(measured) < 0.05 * 100, f"no growth outside lock-in (mu = {mu}): {measured} 1/s"


# -- fields ---------------------------------------------------------------------------------------
def test_generated_field_matches_squeal_analyse_seed(driver: Driver) -> None:
    params = make_params("paper", {"nx": 60, "nz": 40})
    driver.start(nx=60, nz=40, field_sigma_pa=500e6, field_patch_m=2e-3, field_seed=11, mu=0.3)
    E = sample_cell_modulus(params, 500e6, 2e-3, np.random.default_rng(np.random.SeedSequence(11)))
    got = {n: driver.get(n) for n in [*REAL_OUTPUTS, "unstable"]}
    assert_matches(got, expected_outputs(params, 0.3, E), "generated field")
    assert got["normal_force_n"] != pytest.approx(expected_outputs(params, 0.3)["normal_force_n"], rel=1e-9)


def test_field_file_and_support_displacement_input(driver: Driver, tmp_path: Path) -> None:
    params = make_params("paper", {"nx": 30, "nz": 20})
    E = sample_cell_modulus(params, 300e6, 3e-3, np.random.default_rng(5))
    path = tmp_path / "field.npy"
    np.save(path, E)
    driver.start(nx=30, nz=20, field_file=str(path), mu=0.25)
    assert_matches({n: driver.get(n) for n in [*REAL_OUTPUTS, "unstable"]}, expected_outputs(params, 0.25, E), "file")
    driver.set("support_displacement_m", 0.3e-3)
    driver.set("mu", 0.35)
    driver.step(0.0, 1e-4)
    want = expected_outputs(params.with_displacement(0.3e-3), 0.35, E)
    assert_matches({n: driver.get(n) for n in [*REAL_OUTPUTS, "unstable"]}, want, "after input change")


# -- bad input (docs/fmu.md, "Status codes") ----------------------------------------------------
BAD_PARAMETERS = [
    ({"disc_stiffness_n_per_m": -1.0}, "disc_stiffness_n_per_m: must be positive"),
    ({"mu": -0.1}, "mu: friction coefficient must be finite and >= 0"),
    ({"field_file": "/nonexistent/field.npy"}, "field file '/nonexistent/field.npy' does not exist"),
    ({"preset": "nope"}, "preset: unknown preset 'nope'"),
    ({"support_displacement_m": -1e-3}, "lifts off the disc completely"),
    ({"response_limit_m": 0.0}, "response_limit_m: must be positive"),
]
ERROR, DISCARD = 3, 2


def assert_initialisation_fails(driver: Driver, message: str, **values: Any) -> None:
    """exitInitializationMode returns Error with the reason logged; every doStep then returns Error."""
    driver.setup(**values)
    with pytest.raises(FMICallException) as info:
        driver.fmu.exitInitializationMode()
    assert info.value.status == ERROR
    assert any(s == ERROR and "initialisation failed: " in m and message in m for s, m in driver.messages), (
        driver.messages
    )
    with pytest.raises(FMICallException) as info:
        driver.step(0.0, 1e-4)
    assert info.value.status == ERROR
    status, last = driver.messages[-1]
    assert status == ERROR and "the instance did not initialise: " in last and message in last, last


@pytest.mark.parametrize(("values", "message"), BAD_PARAMETERS, ids=[m.split(":")[0][:20] for _, m in BAD_PARAMETERS])
def test_bad_parameters_make_exit_initialization_return_error(driver: Driver, values: dict, message: str) -> None:
    assert_initialisation_fails(driver, message, **values)


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_simulate_fmu_with_bad_parameter_stops_at_initialisation(fmu_paths: dict[int, Path], v: int) -> None:
    values = {"nx": 30, "nz": 20, "pad_mass_kg": -0.07}
    with pytest.raises(FMICallException, match=f"fmi{v}ExitInitializationMode failed with status 3"):
        simulate_fmu(str(fmu_paths[v]), start_values=values, stop_time=1e-3, output=["normal_force_n"])


def test_malformed_field_file(driver: Driver, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("1,2,x\n")
    assert_initialisation_fails(driver, "CSV row 1 has a value that is not a number", field_file=str(bad))


def test_wrong_field_shape(version: int, unzipped: dict[int, Path], tmp_path: Path) -> None:
    d = Driver(version, unzipped[version], name="shape")
    try:
        if version == 2:
            path = tmp_path / "small.csv"
            np.savetxt(path, np.full((3, 4), 3e9), delimiter=",")
            message = "field has shape (3, 4), expected (nz, nx) = (20, 30)"
            assert_initialisation_fails(d, message, nx=30, nz=20, field_file=str(path))
        else:
            d.setup(nx=30, nz=20)
            with pytest.raises(FMICallException) as info:
                d.set("cell_young_modulus_pa", np.full(100, 3e9))
            assert info.value.status == ERROR  # the count does not match the (nz, nx) array
            assert "hold 600 values, but nValues = 100" in d.log_text()
    finally:
        d.close()


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [("mu", -0.2, "mu: friction coefficient must be finite and >= 0"), ("support_displacement_m", -1e-3, "lifts off")],
)
def test_step_without_equilibrium_is_discarded_and_can_be_repeated(
    driver: Driver, name: str, value: float, message: str
) -> None:
    driver.start(nx=30, nz=20)
    driver.step(0.0, 1e-4)
    names = [*REAL_OUTPUTS, *RESPONSE]
    before = {n: driver.get(n) for n in names}
    driver.set(name, value)
    with pytest.raises(FMICallException) as info:
        driver.step(1e-4, 1e-4)
    assert info.value.status == DISCARD
    assert any(s == DISCARD and message in m for s, m in driver.messages)
    assert {n: driver.get(n) for n in names} == before  # the last good outputs and response remain
    if driver.version == 2:
        assert not driver.fmu.getBooleanStatus(fmi2Terminated)  # the instance may go on
        assert driver.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(1e-4)
    driver.set(name, 0.3 if name == "mu" else PAPER.support_displacement_m)
    driver.step(1e-4, 1e-4)  # the same step again, with valid inputs
    assert driver.get("disc_displacement_m") != before["disc_displacement_m"]


def test_fixed_parameter_set_after_initialisation_is_an_error(driver: Driver) -> None:
    driver.start(nx=30, nz=20)
    for name, value in (("pad_mass_kg", 0.5), ("nx", 40)):
        with pytest.raises(FMICallException) as info:
            driver.set(name, value)
        assert info.value.status == ERROR
        assert f"cannot set {name}: {name} is a parameter (variability fixed)" in driver.log_text()
    assert driver.get("pad_mass_kg") == PAPER.pad_mass_kg and driver.get("nx") == 30  # unchanged
    driver.set("mu", 0.25)  # inputs may change
    driver.step(0.0, 1e-4)
    assert driver.get("normal_force_n") == pytest.approx(
        expected_outputs(make_params("paper", {"nx": 30, "nz": 20}), 0.25)["normal_force_n"], rel=1e-12
    )


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_lock_in_response_saturates_instead_of_overflowing(fmu_paths: dict[int, Path], v: int) -> None:
    # at the default mu = 0.3 (inside lock-in) 1 s of response would reach ~1e140 m and then NaN
    names = ["disc_displacement_m", "pad_displacement_m", "pad_rotation_rad", "response_saturated"]
    result = simulate_fmu(
        str(fmu_paths[v]), stop_time=1.0, output_interval=1e-3, start_values={"response_model": "linear"}, output=names
    )
    for name in names[:3]:
        assert np.all(np.isfinite(result[name])), name
    assert np.max(np.abs(result["disc_displacement_m"])) <= 1.0  # response_limit_m
    saturated = result["response_saturated"].astype(bool)
    assert not saturated[0] and saturated[-1]
    first = int(np.argmax(saturated))  # growth from 1e-6 m at ~447 1/s: not within the default experiment
    assert DEFAULT_EXPERIMENT["stopTime"] < result["time"][first] < 0.1


def test_a_step_whose_growth_overflows_is_discarded(driver: Driver) -> None:
    driver.start(nx=30, nz=20, response_model="linear")  # mu = 0.3: growth about 447 1/s
    with pytest.raises(FMICallException) as info:
        driver.step(0.0, 5.0)  # exp(447 * 5) overflows a double
    assert info.value.status == DISCARD
    assert "the time response overflows within one step of 5 s" in driver.log_text()
    assert driver.get("disc_displacement_m") == 1e-6
    driver.step(0.0, 1e-4)


# -- instances, reset, state ----------------------------------------------------------------------
def test_two_instances_with_different_fields_stay_independent(version: int, unzipped: dict[int, Path]) -> None:
    params = make_params("paper", {"nx": 40, "nz": 30})
    a = Driver(version, unzipped[version], name="a")
    b = Driver(version, unzipped[version], name="b")
    try:
        a.start(nx=40, nz=30, field_sigma_pa=600e6, field_patch_m=2e-3, field_seed=1, mu=0.3)
        b.start(nx=40, nz=30, field_sigma_pa=600e6, field_patch_m=2e-3, field_seed=2, mu=0.3)
        for k in range(3):
            a.set("mu", 0.28 + 0.01 * k)
            a.step(k * 1e-4, 1e-4)
            b.step(k * 1e-4, 1e-4)
        fields = {
            s: sample_cell_modulus(params, 600e6, 2e-3, np.random.default_rng(np.random.SeedSequence(s)))
            for s in (1, 2)
        }
        names = [*REAL_OUTPUTS, "unstable"]
        assert_matches({n: a.get(n) for n in names}, expected_outputs(params, 0.30, fields[1]), "a")
        assert_matches({n: b.get(n) for n in names}, expected_outputs(params, 0.3, fields[2]), "b")
        assert a.get("normal_force_n") != b.get("normal_force_n")
    finally:
        a.close()
        b.close()


def test_reset_and_reinitialise(driver: Driver) -> None:
    driver.start(nx=30, nz=20, mu=0.31, initial_disc_displacement_m=2e-6)
    first = {n: driver.get(n) for n in [*REAL_OUTPUTS, *RESPONSE]}
    assert first["disc_displacement_m"] == 2e-6
    for k in range(5):
        driver.step(k * 1e-4, 1e-4)
    assert driver.get("disc_displacement_m") != first["disc_displacement_m"]
    driver.fmu.reset()
    assert driver.get("nx") == PAPER.nx  # back to the defaults
    driver.start(nx=30, nz=20, mu=0.31, initial_disc_displacement_m=2e-6)
    assert {n: driver.get(n) for n in [*REAL_OUTPUTS, *RESPONSE]} == first


def test_fmu_state_round_trip(driver: Driver) -> None:
    driver.start(nx=30, nz=20, mu=0.305)
    for k in range(3):
        driver.step(k * 1e-4, 1e-4)
    names = [*REAL_OUTPUTS, *RESPONSE]
    fmu = driver.fmu
    v2 = driver.version == 2
    state = fmu.getFMUstate() if v2 else fmu.getFMUState()
    serialized = fmu.serializeFMUstate(state) if v2 else fmu.serializeFMUState(state)

    def run() -> list[dict[str, float]]:
        rows = []
        for k in range(3, 8):
            driver.set("mu", 0.3 + 0.003 * k)
            driver.step(k * 1e-4, 1e-4)
            rows.append({n: driver.get(n) for n in names})
        return rows

    reference = run()
    (fmu.setFMUstate if v2 else fmu.setFMUState)(state)
    driver.set("mu", 0.305)
    assert run() == reference
    restored = fmu.deSerializeFMUstate(serialized) if v2 else fmu.deserializeFMUState(serialized)
    (fmu.setFMUstate if v2 else fmu.setFMUState)(restored)
    driver.set("mu", 0.305)
    assert run() == reference


# -- the FMU in a plain interpreter ---------------------------------------------------------------
_FRESH = textwrap.dedent(
    """
    import json, os, sys
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]  # no installed squeal
    sys.path[:] = [p for p in sys.path if os.path.abspath(p or ".") != {repo!r}]
    if {block_scipy!r}:
        sys.modules["scipy"] = None  # as if scipy were not installed
    from fmpy import simulate_fmu
    messages = []
    try:
        r = simulate_fmu({path!r}, stop_time=1e-3, output_interval=1e-4, start_values={{"nx": 30, "nz": 20}},
                         debug_logging=True, output=["normal_force_n"],
                         logger=lambda *args: messages.append(args[-1].decode()))
        ok = True
    except Exception as exc:
        ok = False
        messages.append(str(exc))
    core = sys.modules.get("squeal_model")
    print(json.dumps({{"ok": ok, "core": getattr(core, "__file__", None), "messages": messages}}), flush=True)
    """
)  # and the interpreter exits normally (tests/fmu/test_exit.py repeats that under MALLOC_PERTURB_)


def _fresh(path: Path, v: int, block_scipy: bool, cwd: Path) -> dict[str, Any]:
    repo = str(Path(__file__).resolve().parents[2])
    code = _FRESH.format(repo=repo, block_scipy=block_scipy, path=str(path), v=v)
    env = {**os.environ, "XDG_CACHE_HOME": str(cwd / "cache")}  # the slaves' copy of the core (docs/fmu.md)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, env=env, timeout=120)
    assert out.returncode == 0, out.stderr  # FMI 3.0 with scipy missing used to end with a segmentation fault
    report: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    report["output"] = out.stdout + out.stderr  # fmpy prints an FMI 3.0 FMU's log messages
    return report


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_core_travels_inside_the_fmu(fmu_paths: dict[int, Path], v: int, tmp_path: Path) -> None:
    report = _fresh(fmu_paths[v], v, block_scipy=False, cwd=tmp_path)
    assert report["ok"], report["messages"]
    # the FMU's resources/squeal_model, imported from the slaves' per-user copy (fmu.slave_support.use_cached_core)
    assert Path(report["core"]).is_relative_to(tmp_path / "cache" / "squeal"), report["core"]


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_missing_scipy_fails_instantiation_in_fmpy(fmu_paths: dict[int, Path], v: int, tmp_path: Path) -> None:
    report = _fresh(fmu_paths[v], v, block_scipy=True, cwd=tmp_path)
    assert not report["ok"]
    text = "\n".join([*report["messages"], report["output"]])
    assert "cannot import 'scipy'" in text and "needs numpy and scipy" in text, text


# -- model description (units, limits, experiment, structure) -------------------------------------
def _variables(unzipdir: Path) -> tuple[ElementTree.Element, dict[str, ElementTree.Element]]:
    """The model description's root and, per variable name, the element with its attributes."""
    root = ElementTree.parse(unzipdir / "modelDescription.xml").getroot()
    if root.attrib["fmiVersion"].startswith("2"):
        return root, {sv.attrib["name"]: next(iter(sv)) for sv in root.iter("ScalarVariable")}
    return root, {e.attrib["name"]: e for e in root.find("ModelVariables") or []}


def test_units_and_unit_definitions(unzipped: dict[int, Path], version: int) -> None:
    root, elements = _variables(unzipped[version])
    definitions = {u.attrib["name"]: u.find("BaseUnit") for u in root.iter("Unit")}
    specs = [*VARIABLES, *(FMI3_ARRAYS if version == 3 else ())]
    for spec in specs:
        if spec.kind == "Real":
            assert elements[spec.name].attrib.get("unit", "") == spec.unit, spec.name
    used = {spec.unit for spec in specs if spec.kind == "Real" and spec.unit}
    assert used <= set(definitions)
    for unit in used:
        base = definitions[unit]
        assert base is not None and {k: int(v) for k, v in base.attrib.items()} == UNIT_DEFINITIONS[unit], unit
    assert definitions["N/m"].attrib == {"kg": "1", "s": "-2"}  # type: ignore[union-attr]
    if version == 3:
        assert elements["time"].attrib["unit"] == "s"


def test_limits_are_declared(unzipped: dict[int, Path], version: int) -> None:
    _, elements = _variables(unzipped[version])
    for spec in VARIABLES:
        attrib = elements[spec.name].attrib
        assert ("min" in attrib) == (spec.minimum is not None) and ("max" in attrib) == (spec.maximum is not None)
        if spec.minimum is not None:
            assert float(attrib["min"]) == spec.minimum, spec.name
    assert elements["mu"].attrib["min"] == "0"
    assert elements["disc_mass_kg"].attrib["min"] == "5e-324"  # > 0, as an inclusive FMI minimum
    assert (elements["nx"].attrib["min"], elements["nz"].attrib["max"]) == ("2", "100000")


def test_default_experiment_shows_lock_in_growth_without_saturation(fmu_paths: dict[int, Path], version: int) -> None:
    md = read_model_description(str(fmu_paths[version]))
    assert md.defaultExperiment is not None
    assert float(md.defaultExperiment.stopTime) == DEFAULT_EXPERIMENT["stopTime"]
    assert float(md.defaultExperiment.stepSize) == DEFAULT_EXPERIMENT["stepSize"]
    names = ["disc_displacement_m", "response_saturated", "unstable", "contact_columns"]
    result = simulate_fmu(str(fmu_paths[version]), start_values={"response_model": "linear"}, output=names)
    assert result["time"][-1] == pytest.approx(DEFAULT_EXPERIMENT["stopTime"])
    assert result["unstable"].all() and not result["response_saturated"].any()
    assert np.abs(result["disc_displacement_m"][-200:]).max() > 100 * 1e-6  # grown from the 1e-6 m start
    # the default, nonlinear response: the 1e-6 m start opens every column at times and stays bounded
    result = simulate_fmu(str(fmu_paths[version]), output=names)
    y = np.abs(result["disc_displacement_m"])
    assert np.all(np.isfinite(y)) and y.max() < 2e-6 and not result["response_saturated"].any()
    assert result["contact_columns"].min() == 0


def test_outputs_declare_no_direct_feed_through(fmu_paths: dict[int, Path], version: int) -> None:
    md = read_model_description(str(fmu_paths[version]))
    assert {o.variable.name for o in md.outputs} == {v.name for v in ALL_OUTPUTS}
    assert all(o.dependencies == [] for o in md.outputs)  # declared and empty: outputs change only in doStep


def test_fmi3_variable_step_size_and_array_names(fmu_paths: dict[int, Path], unzipped: dict[int, Path]) -> None:
    md = read_model_description(str(fmu_paths[3]))
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    # with a fixed-step master that needs a shorter last step (0.09 -> 0.1), the FMU must accept it
    result = simulate_fmu(str(fmu_paths[3]), stop_time=0.1, output_interval=0.03, output=["normal_force_n"])
    assert result["time"][-1] == pytest.approx(0.1)
    by_name = {v.name: v for v in md.modelVariables}
    assert not by_name["young_modulus_pa"].dimensions  # the scalar E0, as in FMI 2.0
    assert len(by_name["cell_young_modulus_pa"].dimensions) == 2
    columns = by_name["column_stiffness_n_per_m"]
    assert (columns.causality, columns.variability, columns.initial) == ("calculatedParameter", "fixed", "calculated")
    assert columns in [u.variable for u in md.initialUnknowns]
    assert columns not in [o.variable for o in md.outputs]  # not recorded at every step
