"""The native (C) FMUs in fmpy and in the C importer: same variables and behaviour as the pythonfmu FMUs.

Outputs are compared with the library (``squeal_model.analyse``) and the time response with the
pythonfmu FMUs' unit (:class:`fmu.adapter.SquealUnit`) driven through the same inputs, to 1e-9
relative. Marker ``fmu``.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmu.adapter import SquealUnit
from fmu.native.build import MODEL_IDENTIFIER, build_native_fmus, linux_compiler, source_files
from fmu.variables import ALL_OUTPUTS, FMI3_ARRAYS, OUTPUTS, TRANSIENT_VARIABLES, VARIABLES
from squeal_model import SquealError, column_stiffness, make_params

from .c_harness import ExtractedFmu, run_harness
from .conftest import Driver
from .native_support import missing
from .test_fmu import expected_outputs as expected

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(missing(linux_compiler() is None), reason="no C compiler (gcc/cc) to build the native FMUs"),
]

RTOL = 1e-9
SMALL = {"nx": 30, "nz": 20}
ANALYSIS = [v.name for v in OUTPUTS if v.kind == "Real" and not v.name.endswith(("_m", "_rad"))]
ANALYSIS += ["contact_length_m"]
RESPONSE = ("disc_displacement_m", "pad_displacement_m", "pad_rotation_rad")
REAL_OUTPUTS = [v.name for v in ALL_OUTPUTS if v.kind == "Real"]
INT_OUTPUTS = [v.name for v in ALL_OUTPUTS if v.kind == "Integer"]


@pytest.fixture(scope="module")
def native_paths(tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    fmi2, fmi3 = build_native_fmus(tmp_path_factory.mktemp("native_fmus"))
    return {2: fmi2, 3: fmi3}


@pytest.fixture(scope="module")
def native_unzipped(native_paths: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> dict[int, Path]:
    return {v: Path(extract(str(p), str(tmp_path_factory.mktemp(f"native{v}")))) for v, p in native_paths.items()}


@pytest.fixture
def native(version: int, native_unzipped: dict[int, Path]) -> Iterator[Driver]:
    d = Driver(version, native_unzipped[version])
    yield d
    d.close()


def close(a: float, b: float, scale: float = 0.0) -> bool:
    return abs(a - b) <= RTOL * max(abs(b), scale)


def assert_outputs(d: Driver, want: dict[str, float | bool], where: str) -> None:
    for name, value in want.items():
        got = d.get(name)
        if isinstance(value, bool):
            assert got == value, f"{where}: {name} {got} != {value}"
        else:
            assert close(got, value), f"{where}: {name} {got!r} != core {value!r}"


# -- the FMU files ---------------------------------------------------------------------------
def test_squeal_fmu_build_writes_the_native_fmus_too(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "squeal_model", "fmu", "build", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    names = {Path(line).name for line in out.stdout.split()}
    assert {"SquealPinOnDisc-native.fmu", "SquealPinOnDisc-native-fmi3.fmu"} <= names
    assert len(names) == 4
    for name in names:
        assert (tmp_path / name).is_file()


def test_linux_binary_needs_no_python(native_unzipped: dict[int, Path], version: int) -> None:
    readelf = shutil.which("readelf")
    if missing(readelf is None):
        pytest.skip("readelf (binutils) is not installed")
    assert readelf is not None, "readelf (binutils) is missing in CI"
    binary = ExtractedFmu(native_unzipped[version]).binary
    dynamic = subprocess.run([readelf, "-d", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = {line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line}
    assert "python" not in dynamic.lower()
    assert needed <= {"libc.so.6", "libm.so.6"}, needed


def test_fmu_carries_sources_and_build_description(native_paths: dict[int, Path], version: int, tmp_path: Path) -> None:
    names = set(zipfile.ZipFile(native_paths[version]).namelist())
    # the Reference-FMUs layout: the physics, the field reader, the shared instance layer, this version's entry points
    layout = {"model.c", "model.h", "field.c", "field.h", "instance.c", "instance.h", f"fmi{version}.c"}
    sources = {f"sources/{n}" for n in layout} | {"sources/squeal_fmu_vars.h", "sources/buildDescription.xml"}
    headers = {f"sources/fmi{version}Functions.h", f"sources/fmi{version}FunctionTypes.h"}
    assert sources | headers <= names
    assert f"sources/fmi{5 - version}.c" not in names
    # a tool can rebuild the binary from sources/ alone, with the flags of buildDescription.xml
    zipfile.ZipFile(native_paths[version]).extractall(tmp_path)
    build = ElementTree.parse(tmp_path / "sources" / "buildDescription.xml").getroot()
    files = [f.attrib["name"] for f in build.iter("SourceFile")]
    assert files == [p.name for p in source_files(version)]
    assert {n for n in layout if n.endswith(".c")} <= set(files)
    assert sorted(n.removeprefix("sources/") for n in names if n.startswith("sources/") and n.endswith(".c")) == files
    if version == 2:
        description = ElementTree.parse(tmp_path / "modelDescription.xml").getroot()
        assert [f.attrib["name"] for f in description.iter("File")] == files
    out = tmp_path / "rebuilt.so"
    cc = linux_compiler()
    assert cc is not None
    cmd = [cc, "-std=c99", "-shared", "-fPIC", "-ffp-contract=off", "-I", str(tmp_path / "sources")]
    subprocess.run([*cmd, *(str(tmp_path / "sources" / f) for f in files), "-o", str(out), "-lm"], check=True)
    assert out.stat().st_size > 0


def test_validate_fmu_reports_no_problem(native_paths: dict[int, Path], version: int) -> None:
    assert validate_fmu(str(native_paths[version])) == []


def _variables(unzipdir: Path) -> dict[str, dict[str, str]]:
    root = ElementTree.parse(unzipdir / "modelDescription.xml").getroot()
    out = {}
    for element in root.find("ModelVariables"):  # type: ignore[union-attr]
        if element.tag == "ScalarVariable":
            kind = element[0]
            attrs = {**element.attrib, "type": kind.tag, **{k: v for k, v in kind.attrib.items() if k != "start"}}
        else:
            attrs = {**element.attrib, "type": element.tag}
            attrs["dims"] = " ".join(d.attrib["valueReference"] for d in element.iter("Dimension"))
        attrs.pop("start", None)
        out[attrs["name"]] = attrs
    return out


def test_variables_are_those_of_the_pythonfmu_fmu(
    native_unzipped: dict[int, Path], unzipped: dict[int, Path], version: int
) -> None:
    """Same names, value references, causalities, variabilities, types (and dimensions) as pythonfmu's."""
    native, python = _variables(native_unzipped[version]), _variables(unzipped[version])
    assert list(native) == list(python)
    keys = ("valueReference", "causality", "variability", "type", "dims")
    for name, attrs in python.items():
        assert {k: native[name].get(k) for k in keys} == {k: attrs.get(k) for k in keys}, name
    # units and limits from fmu/variables.py on every variable that has them
    specs = {v.name: v for v in (*VARIABLES, *(FMI3_ARRAYS if version == 3 else ()))}
    for name, spec in specs.items():
        attrs = native[name]
        if spec.unit and spec.kind == "Real":
            assert attrs.get("unit") == spec.unit, name
        if spec.minimum is not None:
            assert float(attrs["min"]) == spec.minimum, name


def _structure(unzipdir: Path) -> dict[str, Any]:
    root = ElementTree.parse(unzipdir / "modelDescription.xml").getroot()
    experiment = root.find("DefaultExperiment")
    units = {u.attrib["name"]: {b.tag: dict(b.attrib) for b in u} for u in root.iter("Unit")}
    structure = root.find("ModelStructure")
    assert structure is not None
    outputs = {
        (e.tag, e.attrib.get("index", e.attrib.get("valueReference")), e.attrib.get("dependencies"))
        for e in structure.iter()
        if e is not structure
    }
    return {"experiment": None if experiment is None else dict(experiment.attrib), "units": units, "outputs": outputs}


def test_units_experiment_and_structure_are_those_of_the_pythonfmu_fmu(
    native_unzipped: dict[int, Path], unzipped: dict[int, Path], version: int
) -> None:
    native, python = _structure(native_unzipped[version]), _structure(unzipped[version])
    assert native["units"] == python["units"]
    assert {k: float(v) for k, v in native["experiment"].items()} == {
        k: float(v) for k, v in python["experiment"].items()
    }
    assert native["outputs"] == python["outputs"]


def test_model_description_has_units_experiment_and_no_feedthrough(
    native_unzipped: dict[int, Path], version: int
) -> None:
    root = ElementTree.parse(native_unzipped[version] / "modelDescription.xml").getroot()
    units = {u.attrib["name"] for u in root.iter("Unit")}
    assert {v.unit for v in VARIABLES if v.unit} <= units
    assert root.find("DefaultExperiment") is not None
    cs = root.find("CoSimulation")
    assert cs is not None and cs.attrib["modelIdentifier"] == MODEL_IDENTIFIER
    assert cs.attrib["canHandleVariableCommunicationStepSize"] == "true"
    assert cs.attrib["needsExecutionTool"] == "false"
    tag = "Unknown" if version == 2 else "Output"
    outputs = root.find("ModelStructure/Outputs") if version == 2 else root.find("ModelStructure")
    assert outputs is not None
    deps = [e.attrib.get("dependencies") for e in outputs.iter(tag)]
    assert len(deps) == len(ALL_OUTPUTS) and all(d == "" for d in deps)


# -- outputs and time response against the core -------------------------------------------------
@pytest.mark.parametrize("geometry", [{}, {"chamfer_trailing_m": 4e-3, "slot_width_m": 1.5e-3}], ids=["plain", "slot"])
def test_outputs_follow_mu_and_u_as_the_core(native: Driver, geometry: dict[str, float]) -> None:
    native.start(**SMALL, **geometry, mu=0.25)
    params = make_params("paper", {**SMALL, **geometry})
    assert_outputs(native, expected(params, 0.25), "initial")
    t = 0.0
    for mu, u in ((0.3, 0.5e-3), (0.6, 0.5e-3), (0.3, 0.8e-3), (1.0, 0.2e-3)):
        native.set("mu", mu)
        native.set("support_displacement_m", u)
        native.step(t, 1e-5)
        t += 1e-5
        assert_outputs(native, expected(params.with_displacement(u), mu), f"mu = {mu}, u = {u}")


TRANSIENT_OUTPUTS = tuple(v.name for v in TRANSIENT_VARIABLES if v.causality == "output")


def _adapter_run(values: dict[str, Any], schedule: list[tuple[float, float]], fmi3: bool) -> list[dict[str, Any]]:
    unit = SquealUnit(fmi3=fmi3)
    for name, value in values.items():
        unit.set(name, value)
    unit.initialise()
    rows, t = [], 0.0
    for mu, dt in schedule:
        unit.set("mu", mu)
        unit.step(t, dt)
        t += dt
        rows.append({n: unit.get(n) for n in (*RESPONSE, *TRANSIENT_OUTPUTS, "response_saturated")})
    return rows


SCHEDULE = [(0.25, 1e-5)] * 40 + [(0.3, 1e-5)] * 200 + [(0.3, 3e-5)] * 50 + [(0.6, 2e-5)] * 30


@pytest.mark.parametrize("model", ["linear", "nonlinear"])
@pytest.mark.parametrize(
    "values",
    [
        {**SMALL},
        {**SMALL, "response_limit_m": 2e-6},
        {**SMALL, "disc_damping_ratio": 0.01, "pad_damping_ratio": 0.005},
        {**SMALL, "chamfer_leading_m": 3e-3, "slot_width_m": 2e-3, "slot_position_m": 4e-3},
        {**SMALL, "initial_disc_displacement_m": 5e-6},
    ],
    ids=["undamped", "saturated", "damped", "chamfer-slot", "separating"],
)
def test_time_response_matches_the_pythonfmu_unit(native: Driver, values: dict[str, Any], model: str) -> None:
    """Both responses, step by step: the linear one to 1e-9 relative, the nonlinear one to 1e-9 of its amplitude.

    From the default 1e-6 m the nonlinear response opens columns and separates the pad at times.
    """
    values = {**values, "response_model": model}
    want = _adapter_run(values, SCHEDULE, native.version == 3)
    native.start(**values)
    scale = {n: 1e-300 for n in (*RESPONSE, *TRANSIENT_OUTPUTS)}
    if model == "nonlinear":  # kinks: each quantity judged on the size of its own motion
        scale = {n: max(abs(float(r[n])) for r in want) for n in scale}
    t = 0.0
    for (mu, dt), row in zip(SCHEDULE, want, strict=True):
        native.set("mu", mu)
        native.step(t, dt)
        t += dt
        for name in (*RESPONSE, *TRANSIENT_OUTPUTS):
            got = native.get(name)
            assert close(got, row[name], scale=scale[name]), (t, name, got, row[name])
        assert native.get("response_saturated") == row["response_saturated"]
    assert want[-1]["response_saturated"] == ("response_limit_m" in values and model == "linear")
    if model == "nonlinear":
        columns = {r["contact_columns"] for r in want}
        assert len(columns) > 2 and min(columns) < SMALL["nx"]  # columns opened and closed
        if "initial_disc_displacement_m" in values:
            assert 0 in columns  # the pad left the disc: no column in contact, then contact again


def test_fmi3_cell_field_array_matches_the_core(native_unzipped: dict[int, Path]) -> None:
    params = make_params("paper", SMALL)
    rng = np.random.default_rng(7)
    for trial in range(6):
        field = 3e9 * rng.lognormal(0.0, 0.4, size=(20, 30))
        if trial % 2:
            field[:, rng.random(30) < 0.3] = 0.0
        mu = float(rng.uniform(0.1, 0.9))
        d = Driver(3, native_unzipped[3])
        try:
            d.start(**SMALL, cell_young_modulus_pa=field.ravel().tolist(), mu=mu)
            assert_outputs(d, expected(params, mu, field), f"field {trial}")
            k = d.get("column_stiffness_n_per_m", n=30)
            assert np.allclose(k, column_stiffness(params, field), rtol=RTOL, atol=0)
            assert close(d.get("young_modulus_pa"), float(field.mean()))
            assert d.get("cell_young_modulus_pa", n=600) == field.ravel().tolist()
        finally:
            d.close()


@pytest.mark.parametrize("suffix", [".csv", ".npy"])
def test_field_file_matches_the_core(native: Driver, tmp_path: Path, suffix: str) -> None:
    params = make_params("paper", SMALL)
    field = 3e9 * np.random.default_rng(3).lognormal(0.0, 0.3, size=(20, 30))
    path = tmp_path / f"field{suffix}"
    if suffix == ".npy":
        np.save(path, field)
    else:
        np.savetxt(path, field, delimiter=",", fmt="%.17g")
    native.start(**SMALL, field_file=str(path), mu=0.4)
    assert_outputs(native, expected(params, 0.4, np.load(path) if suffix == ".npy" else field), suffix)


# -- statuses (docs/fmu.md "Status codes") ------------------------------------------------------
@pytest.mark.parametrize(
    "values",
    [
        {"disc_mass_kg": -1.0},
        {"nx": 1},
        {"preset": "nope"},
        {"instability_tolerance": -1.0},
        {"response_limit_m": 0.0},
        {"initial_disc_displacement_m": 2.0},
        {"disc_damping_ratio": 1.5},
        {"slot_width_m": -1e-3},
        {"field_file": "/nonexistent/field.csv"},
    ],
)
def test_bad_parameters_fail_initialisation_with_the_pythonfmu_message(native: Driver, values: dict[str, Any]) -> None:
    """Error from ExitInitializationMode, with the words of the pythonfmu FMUs' unit, then Error from DoStep."""
    unit = SquealUnit(fmi3=native.version == 3)
    for name, value in {**SMALL, **values}.items():
        unit.set(name, value)
    with pytest.raises(SquealError) as core:
        unit.initialise()
    assert_initialisation_fails(native, {**SMALL, **values}, str(core.value))


@pytest.mark.parametrize(
    ("values", "message"),
    [
        ({"field_sigma_pa": 1e8}, "field_sigma_pa: the native FMU does not generate random fields"),
        ({"support_displacement_m": -1e-4}, "lifts off the disc completely"),
    ],
)
def test_unsupported_field_and_lift_off_fail_initialisation(
    native: Driver, values: dict[str, Any], message: str
) -> None:
    assert_initialisation_fails(native, {**SMALL, **values}, message)


def assert_initialisation_fails(native: Driver, values: dict[str, Any], message: str) -> None:
    native.setup(**values)
    assert message in native.initialisation_error()
    with pytest.raises(FMICallException) as info:
        native.step(0.0, 1e-5)
    assert info.value.status == 3
    assert "did not initialise" in native.log_text()


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("mu", -0.1, "mu: friction coefficient must be finite and >= 0"),
        ("mu", float("nan"), "mu: friction coefficient must be finite and >= 0"),
        ("support_displacement_m", -1e-4, "lifts off the disc completely"),
    ],
)
def test_inputs_without_equilibrium_discard_the_step_and_keep_outputs(
    native: Driver, name: str, value: float, message: str
) -> None:
    native.start(**SMALL, mu=0.25)
    native.step(0.0, 1e-5)
    before = {n: native.get(n) for n in REAL_OUTPUTS}
    native.set(name, value)
    with pytest.raises(FMICallException) as info:
        native.step(1e-5, 1e-5)
    assert info.value.status == 2  # Discard
    assert message in native.log_text()
    assert {n: native.get(n) for n in REAL_OUTPUTS} == before
    if native.version == 2:
        assert not native.fmu.getBooleanStatus(3)  # fmi2Terminated: a discarded step never terminates
    native.set(name, 0.25 if name == "mu" else 0.5e-3)
    native.step(1e-5, 1e-5)  # valid inputs: the master carries on
    assert close(native.get("normal_force_n"), expected(make_params("paper", SMALL), 0.25)["normal_force_n"])


def test_fixed_parameter_after_initialisation_is_an_error(native: Driver) -> None:
    native.start(**SMALL)
    with pytest.raises(FMICallException) as info:
        native.set("disc_mass_kg", 5.0)
    assert info.value.status == 3
    assert "fixed parameter" in native.log_text()
    assert native.get("disc_mass_kg") == 3.88
    with pytest.raises(FMICallException):
        native.set("normal_force_n", 1.0)  # an output


def test_negative_step_and_step_before_initialisation_are_errors(native: Driver) -> None:
    with pytest.raises(FMICallException) as info:
        native.step(0.0, 1e-5)
    assert info.value.status == 3
    native.start(**SMALL)
    with pytest.raises(FMICallException) as info:
        native.step(0.0, -1e-5)
    assert info.value.status == 3


def test_fmi3_value_counts_are_checked(native_unzipped: dict[int, Path]) -> None:
    d = Driver(3, native_unzipped[3])
    try:
        d.start(**SMALL)
        vr = d.variables["column_stiffness_n_per_m"].valueReference
        with pytest.raises(FMICallException):
            d.fmu.getFloat64([vr], nValues=31)
        assert "nValues = 31" in d.log_text()
        with pytest.raises(FMICallException):
            d.fmu.getFloat64([d.variables["mu"].valueReference], nValues=0)
        assert len(d.fmu.getFloat64([vr], nValues=30)) == 30
    finally:
        d.close()


def test_simulate_fmu_stops_with_error_on_a_bad_parameter(native_paths: dict[int, Path], version: int) -> None:
    messages: list[bytes] = []

    def logger(*args: Any) -> None:  # FMI 2.0: (env, instance, status, category, message); FMI 3.0 without instance
        messages.append(args[-1])

    # an explicit logger: fmpy's FMI 2.0 logger proxy keeps one global Python logger, which an
    # earlier Driver's (freed) callback would otherwise still occupy
    with pytest.raises(FMICallException, match="ExitInitializationMode"):
        simulate_fmu(str(native_paths[version]), start_values={"disc_mass_kg": -1.0}, stop_time=1e-3, logger=logger)
    assert any(b"disc_mass_kg: must be positive" in m for m in messages)


# -- instances, state, reset -----------------------------------------------------------------
def test_two_instances_stay_independent(native_unzipped: dict[int, Path], version: int) -> None:
    a, b = Driver(version, native_unzipped[version], "a"), Driver(version, native_unzipped[version], "b")
    try:
        a.start(**SMALL, mu=0.25)
        b.start(nx=40, nz=10, mu=0.6, support_displacement_m=0.8e-3)
        for i in range(5):
            a.step(i * 1e-5, 1e-5)
            b.step(i * 1e-5, 1e-5)
        assert_outputs(a, expected(make_params("paper", SMALL), 0.25), "instance a")
        assert_outputs(b, expected(make_params("paper", {"nx": 40, "nz": 10}).with_displacement(0.8e-3), 0.6), "b")
    finally:
        a.close()
        b.close()


def _trace(d: Driver, t0: float, n: int) -> list[list[float]]:
    rows = []
    for i in range(n):
        d.set("mu", 0.25 + 0.01 * (i % 7))
        d.step(t0 + i * 1e-5, 1e-5)
        rows.append([d.get(name) for name in (*REAL_OUTPUTS, *INT_OUTPUTS)])
    return rows


def test_fmu_state_get_set_and_serialize_replay_exactly(native: Driver) -> None:
    native.start(**SMALL, mu=0.3)
    _trace(native, 0.0, 10)
    state = native.fmu.getFMUState() if native.version == 3 else native.fmu.getFMUstate()
    first = _trace(native, 1e-4, 20)
    if native.version == 2:
        native.fmu.setFMUstate(state)
        blob = native.fmu.serializeFMUstate(state)
        restored = native.fmu.deSerializeFMUstate(blob)
    else:
        native.fmu.setFMUState(state)
        blob = native.fmu.serializeFMUState(state)
        restored = native.fmu.deserializeFMUState(blob)
    assert _trace(native, 1e-4, 20) == first
    (native.fmu.setFMUstate if native.version == 2 else native.fmu.setFMUState)(restored)
    assert _trace(native, 1e-4, 20) == first
    (native.fmu.freeFMUstate if native.version == 2 else native.fmu.freeFMUState)(state)
    (native.fmu.freeFMUstate if native.version == 2 else native.fmu.freeFMUState)(restored)


def test_reset_returns_to_the_defaults(native: Driver) -> None:
    native.start(**SMALL, mu=0.6, disc_mass_kg=4.0)
    _trace(native, 0.0, 3)
    native.fmu.reset()
    assert native.get("disc_mass_kg") == 3.88 and native.get("mu") == 0.3
    native.start(**SMALL)
    native.step(0.0, 1e-5)
    assert_outputs(native, expected(make_params("paper", SMALL), 0.3), "after reset")


# -- a C importer in an empty environment -------------------------------------------------------
def test_c_importer_with_empty_environment(c_harness: Path, native_unzipped: dict[int, Path], version: int) -> None:
    fmu = ExtractedFmu(native_unzipped[version])
    set_real = "set_real" if version == 2 else "set_float64"
    get_real = "get_real" if version == 2 else "get_float64"
    set_int = "set_int" if version == 2 else "set_uint64"
    names = [*ANALYSIS, "normal_force_n", "max_pressure_pa"]
    script = [
        "instantiate",
        f"{set_int} {fmu.vr('nx')} 30",
        f"{set_int} {fmu.vr('nz')} 20",
        f"{set_real} {fmu.vr('mu')} 0.25",
        "enter_init",
        "exit_init",
        f"{set_real} {fmu.vr('mu')} 0.3",
        "do_step 0 1e-5",
        f"{get_real} " + " ".join(str(fmu.vr(n)) for n in names),
        f"{set_real} {fmu.vr('mu')} -1",
        "do_step 1e-5 1e-5 => discard",
        f"{set_real} {fmu.vr('mu')} 0.3",
        "do_step 1e-5 1e-5",
        "get_state",
        "do_step 2e-5 1e-5",
        "set_state",
        "reset",
        "terminate",
        "free",
    ]
    result = run_harness(c_harness, fmu, script, preload=None, wrapper=["env", "-i"])
    assert result.ok, result.describe()
    got = dict(zip(names, next(c for c in result.calls if c.call.startswith("get_")).values, strict=True))
    want = expected(make_params("paper", SMALL), 0.3)
    for name in names:
        assert close(got[name], float(want[name])), name
    assert "friction coefficient must be finite" in result.log_text()


@pytest.mark.parametrize(
    ("overrides", "mu", "field"),
    [
        ({}, 0.3, False),
        ({"nx": 40, "nz": 8, "pad_offset_m": 0.002, "friction_arm_m": 0.025}, 0.75, True),
        ({"nx": 60, "nz": 6, "tilt_damping_ratio": 0.01, "chamfer_leading_m": 0.004}, 0.25, True),
    ],
    ids=["paper", "field", "damped-chamfer"],
)
def test_outputs_equal_squeal_analyse_json(
    native: Driver, tmp_path: Path, overrides: dict[str, Any], mu: float, field: bool
) -> None:
    """The issue's reference: ``squeal analyse --json`` with the same parameters, mu and field file."""
    params_file = tmp_path / "params.json"
    params_file.write_text(json.dumps(overrides))
    cmd = [sys.executable, "-m", "squeal_model", "analyse", "--json", "--params", str(params_file), "--mu", str(mu)]
    values: dict[str, Any] = {**overrides, "mu": mu}
    if field:
        params = make_params("paper", overrides)
        E = 3e9 * np.random.default_rng(11).lognormal(0.0, 0.5, size=(params.nz, params.nx))
        np.save(tmp_path / "field.npy", E)
        cmd += ["--field", str(tmp_path / "field.npy")]
        values["field_file"] = str(tmp_path / "field.npy")
    ref = json.loads(subprocess.run(cmd, capture_output=True, text=True, check=True).stdout)
    native.start(**values)
    for name in ("normal_force_n", "contact_length_m", "max_pressure_pa"):
        assert close(native.get(name), ref[name]), name
    assert native.get("unstable") == ref["unstable"]
    for k, mode in enumerate(ref["modes"], start=1):
        assert close(native.get(f"mode{k}_frequency_hz"), mode["frequency_hz"]), k
        assert close(native.get(f"mode{k}_growth_rate_per_s"), mode["growth_rate_per_s"]), k
        assert close(native.get(f"mode{k}_damping_ratio"), mode["damping_ratio"]), k


def test_no_memory_error_or_leak_under_valgrind(
    c_harness: Path, native_unzipped: dict[int, Path], version: int
) -> None:
    if missing(shutil.which("valgrind") is None):
        pytest.skip("valgrind is not installed (.ci/run installs it)")
    fmu = ExtractedFmu(native_unzipped[version])
    set_real = "set_real" if version == 2 else "set_float64"
    set_int = "set_int" if version == 2 else "set_uint64"
    script = [
        "instantiate",
        f"{set_int} {fmu.vr('nx')} 30",
        f"{set_int} {fmu.vr('nz')} 20",
        "enter_init",
        "exit_init",
        "do_step 0 1e-5",
        f"{set_real} {fmu.vr('mu')} -1",
        "do_step 1e-5 1e-5 => discard",
        f"{set_real} {fmu.vr('mu')} 0.5",
        "get_state",
        "do_step 1e-5 1e-5",
        "set_state",
        "reset",
        "free",
    ]
    wrapper = ["valgrind", "--error-exitcode=99", "--leak-check=full", "--errors-for-leak-kinds=definite,indirect"]
    result = run_harness(c_harness, fmu, script, preload=None, wrapper=wrapper)
    assert result.ok, result.describe()


@pytest.mark.parametrize(
    "values",
    [
        {"cell_young_modulus_pa": [3e9] * 600, "young_modulus_pa": 2e9},
        {"cell_young_modulus_pa": [3e9] * 600, "field_file": "/tmp/any.csv"},
        {"cell_young_modulus_pa": [3e9] * 599 + [-1.0]},
    ],
    ids=["with-E0", "with-file", "negative"],
)
def test_fmi3_field_sources_conflict_or_bad_values_fail_as_pythonfmu(
    native_unzipped: dict[int, Path], values: dict[str, Any]
) -> None:
    unit = SquealUnit(fmi3=True)
    for name, value in {**SMALL, **values}.items():
        if name == "cell_young_modulus_pa":
            unit.set_field_array(value)
        else:
            unit.set(name, value)
    with pytest.raises(SquealError) as core:
        unit.initialise()
    d = Driver(3, native_unzipped[3])
    try:
        assert_initialisation_fails(d, {**SMALL, **values}, str(core.value))
    finally:
        d.close()
