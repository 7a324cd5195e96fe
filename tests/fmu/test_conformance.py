"""FMI conformance at the edges, on all four FMUs (pythonfmu FMI 2.0/3.0, native C FMI 2.0/3.0; marker ``fmu``).

What a system-simulation tool's master does that our own drivers did not: retry a discarded
step with a shorter one, call the FMI functions out of the standard's order, pass a step size
<= 0 or a communication point that is not the FMU's time, instantiate with a wrong GUID, restore
a corrupted state. The native FMUs' Windows DLLs run the same C importer scripts under wine.
"""

from __future__ import annotations

import contextlib
import math
import shutil
from collections.abc import Iterator
from ctypes import byref
from pathlib import Path
from typing import Any

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2LastSuccessfulTime
from fmpy.fmi3 import fmi3Boolean, fmi3Float64

from fmu.adapter import SquealUnit
from fmu.native.build import windows_compiler
from squeal_model import SquealError

from .c_harness import ExtractedFmu, HarnessError, compile_windows_harness, run_harness
from .conftest import Driver
from .native_support import missing

pytestmark = pytest.mark.fmu

SMALL = {"nx": 30, "nz": 20}
RESPONSE = ("disc_displacement_m", "pad_displacement_m", "pad_rotation_rad")
OK, DISCARD, ERROR = 0, 2, 3
KINDS = [("python", 2), ("python", 3), ("native", 2), ("native", 3)]
IDS = ["py-fmi2", "py-fmi3", "native-fmi2", "native-fmi3"]


@pytest.fixture(params=KINDS, ids=IDS)
def kind(request: pytest.FixtureRequest) -> tuple[str, int]:
    return request.param  # type: ignore[no-any-return]


@pytest.fixture
def fmu_dir(kind: tuple[str, int], request: pytest.FixtureRequest) -> Path:
    family, version = kind
    dirs = request.getfixturevalue("unzipped" if family == "python" else "native_dirs")
    return Path(dirs[version])


@pytest.fixture
def inst(kind: tuple[str, int], fmu_dir: Path) -> Iterator[Driver]:
    d = Driver(kind[1], fmu_dir)
    yield d
    with contextlib.suppress(FMICallException):
        d.close()


def status_of(call: Any, *args: Any, **kwargs: Any) -> int:
    """The FMI status of one fmpy call (0 when it returns normally)."""
    try:
        call(*args, **kwargs)
    except FMICallException as exc:
        return int(exc.status)
    return OK


def errors(d: Driver) -> list[str]:
    return [m for s, m in d.messages if s == ERROR]


#: The linearised time response (the one whose long steps overflow), on all four FMUs.
LINEAR = {"response_model": "linear"}


def unit_response(values: dict[str, Any], steps: list[tuple[float, float]]) -> list[dict[str, float]]:
    """The linearised response of the pythonfmu FMUs' unit after each step (a step that fails is skipped)."""
    unit = SquealUnit()
    for name, value in {**values, "response_model": "linear"}.items():
        unit.set(name, value)
    unit.initialise()
    rows = []
    for t, dt in steps:
        with contextlib.suppress(SquealError):
            unit.step(t, dt)
        rows.append({n: float(unit.get(n)) for n in RESPONSE})
    return rows


def close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-9 * abs(b)


# -- 1. recovery after Discard ------------------------------------------------------------------------
RETRY = [(0.0, 1e-5), (1e-5, 10.0), (1e-5, 1e-5), (2e-5, 1e-5)]


def test_a_shorter_step_after_a_discarded_long_one_succeeds(kind: tuple[str, int], inst: Driver) -> None:
    """init, doStep(0, 1e-5) OK, doStep(1e-5, 10) Discard, doStep(1e-5, 1e-5) OK and the response goes on."""
    inst.start(**SMALL, **LINEAR)  # mu = 0.3: lock-in, the response grows at ~450 1/s
    want = unit_response(SMALL, RETRY)
    inst.step(0.0, 1e-5)
    assert status_of(inst.step, 1e-5, 10.0) == DISCARD
    assert "overflows" in inst.log_text()
    for name in RESPONSE:  # the discarded step changed nothing
        assert close(inst.get(name), want[1][name]), name
    for (t, dt), row in zip(RETRY[2:], want[2:], strict=True):
        inst.step(t, dt)
        for name in RESPONSE:
            assert close(inst.get(name), row[name]), (t, name)


@pytest.fixture(scope="module")
def win_harness(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if missing(windows_compiler() is None or shutil.which("wine") is None):
        pytest.skip("needs Debian's gcc-mingw-w64-x86-64 and wine (.ci/run installs them)")
    try:
        return compile_windows_harness(tmp_path_factory.mktemp("win_harness"))
    except HarnessError as exc:
        pytest.fail(str(exc))


def wine_env(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    prefix = tmp_path_factory.getbasetemp() / "wineprefix"  # one prefix per session (its creation is slow)
    return {"WINEPREFIX": str(prefix), "WINEDEBUG": "-all", "HOME": str(prefix.parent), "PATH": "/usr/bin:/bin"}


def _set(fmu: ExtractedFmu, name: str, value: float) -> str:
    if name in ("nx", "nz"):
        return f"{'set_int' if fmu.version == 2 else 'set_uint64'} {fmu.vr(name)} {int(value)}"
    return f"{'set_real' if fmu.version == 2 else 'set_float64'} {fmu.vr(name)} {value!r}"


def _get(fmu: ExtractedFmu, names: tuple[str, ...]) -> str:
    return f"{'get_real' if fmu.version == 2 else 'get_float64'} " + " ".join(str(fmu.vr(n)) for n in names)


@pytest.mark.parametrize("platform", ["linux", "windows"])
@pytest.mark.parametrize("version", [2, 3])
def test_native_recovers_after_discard_in_a_c_importer(
    native_dirs: dict[int, Path],
    c_harness: Path,
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    version: int,
    platform: str,
) -> None:
    """The same script in the C importer on Linux and (cross-compiled, under wine) on Windows."""
    windows = platform == "windows"
    harness = request.getfixturevalue("win_harness") if windows else c_harness
    fmu = ExtractedFmu(native_dirs[version], windows=windows)
    script = ["instantiate", *(_set(fmu, n, v) for n, v in SMALL.items())]
    script += [f"set_string {fmu.vr('response_model')} linear", "enter_init", "exit_init"]
    script += ["do_step 0 1e-5", "do_step 1e-5 10.0 => discard", "do_step 1e-5 1e-5", _get(fmu, RESPONSE)]
    script += ["do_step 2e-5 1e-5", _get(fmu, RESPONSE), "terminate", "free"]
    wrapper = ["wine"] if windows else []
    env = wine_env(tmp_path_factory) if windows else None
    result = run_harness(harness, fmu, script, preload=None, wrapper=wrapper, env=env, timeout=600)
    assert result.ok, result.describe()
    want = unit_response(SMALL, RETRY)
    gets = [c for c in result.calls if c.call.startswith("get_")]
    for call, row in zip(gets, want[2:], strict=True):
        for name, value in zip(RESPONSE, call.values, strict=True):
            assert close(float(value), row[name]), (name, value, row[name])


NONLINEAR = (*RESPONSE, "disc_velocity_m_per_s", "dynamic_normal_force_n", "dynamic_contact_length_m")


@pytest.mark.parametrize("platform", ["linux", "windows"])
@pytest.mark.parametrize("version", [2, 3])
def test_native_nonlinear_response_in_a_c_importer(
    native_dirs: dict[int, Path],
    c_harness: Path,
    request: pytest.FixtureRequest,
    tmp_path_factory: pytest.TempPathFactory,
    version: int,
    platform: str,
) -> None:
    """The default nonlinear transient in the C importer on Linux and under wine on Windows, as the unit's.

    300 steps of 10 us at mu = 0.3 from the default 1e-6 m: columns open and close, the pad separates at
    times; every 50 steps the outputs must equal the pythonfmu FMUs' unit to 1e-9 of each one's range.
    """
    windows = platform == "windows"
    harness = request.getfixturevalue("win_harness") if windows else c_harness
    fmu = ExtractedFmu(native_dirs[version], windows=windows)
    get_int = f"{'get_int' if version == 2 else 'get_int32'} {fmu.vr('contact_columns')}"
    script = ["instantiate", *(_set(fmu, n, v) for n, v in SMALL.items()), "enter_init", "exit_init"]
    for k in range(300):
        script.append(f"do_step {k * 1e-5!r} 1e-5")
        if k % 50 == 49:
            script += [_get(fmu, NONLINEAR), get_int]
    script += ["terminate", "free"]
    wrapper = ["wine"] if windows else []
    env = wine_env(tmp_path_factory) if windows else None
    result = run_harness(harness, fmu, script, preload=None, wrapper=wrapper, env=env, timeout=600)
    assert result.ok, result.describe()
    unit = SquealUnit(fmi3=version == 3)
    for name, value in SMALL.items():
        unit.set(name, value)
    unit.initialise()
    want = []
    for k in range(300):
        unit.step(k * 1e-5, 1e-5)
        want.append({n: unit.get(n) for n in (*NONLINEAR, "contact_columns")})
    scale = {n: max(abs(float(r[n])) for r in want) for n in NONLINEAR}
    gets = [c for c in result.calls if c.call.startswith("get_")]
    rows = want[49::50]
    assert len(gets) == 2 * len(rows)
    for (reals, ints), row in zip(zip(gets[::2], gets[1::2], strict=True), rows, strict=True):
        for name, value in zip(NONLINEAR, reals.values, strict=True):
            assert abs(float(value) - row[name]) <= 1e-9 * scale[name], (name, value, row[name])
        assert int(ints.values[0]) == row["contact_columns"]
    assert len({r["contact_columns"] for r in want}) > 2  # the run crossed kinks


# -- 3. time and step checks ------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.0, -1e-5, math.nan, math.inf])
def test_a_step_size_that_is_not_positive_and_finite_is_an_error(inst: Driver, dt: float) -> None:
    inst.start(**SMALL)
    inst.step(0.0, 1e-5)
    before = {n: inst.get(n) for n in RESPONSE}
    assert status_of(inst.step, 1e-5, dt) == ERROR
    assert any("communication step size must be finite and > 0" in m for m in errors(inst)), inst.messages
    assert {n: inst.get(n) for n in RESPONSE} == before
    inst.step(1e-5, 1e-5)  # the instance goes on from where it was
    if inst.version == 2:
        assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(2e-5, rel=1e-12)


@pytest.mark.parametrize("t", [1e-5, 2e-5 * (1 + 1e-7), 0.0, math.nan])
def test_a_communication_point_that_is_not_the_current_time_is_an_error(inst: Driver, t: float) -> None:
    inst.start(**SMALL)
    inst.step(0.0, 1e-5)
    inst.step(1e-5, 1e-5)  # the FMU is at 2e-5 s
    before = {n: inst.get(n) for n in RESPONSE}
    assert status_of(inst.step, t, 1e-5) == ERROR
    assert any("is not the FMU's current time 2e-05 s" in m for m in errors(inst)), inst.messages
    assert {n: inst.get(n) for n in RESPONSE} == before
    inst.step(2e-5 * (1 + 1e-12), 1e-5)  # within a relative 1e-9: the master's round-off is accepted


def test_last_successful_time_after_ok_discard_and_error(kind: tuple[str, int], fmu_dir: Path) -> None:
    """FMI 3.0 doStep's lastSuccessfulTime (FMI 2.0 fmi2GetRealStatus) is the FMU's time after each outcome."""
    version = kind[1]
    d = Driver(version, fmu_dir)
    try:
        d.start(**SMALL, **LINEAR)

        def step(t: float, dt: float) -> tuple[int, float]:
            if version == 2:
                status = status_of(d.fmu.doStep, t, dt)
                return status, float(d.fmu.getRealStatus(fmi2LastSuccessfulTime))
            fmu = d.fmu
            flags = [fmi3Boolean(False) for _ in range(3)]
            last = fmi3Float64(-1.0)
            status = status_of(
                fmu.fmi3DoStep, fmu.component, t, dt, fmi3Boolean(False), *(byref(f) for f in flags), byref(last)
            )
            return status, float(last.value)

        assert step(0.0, 1e-5) == (OK, pytest.approx(1e-5))
        assert step(1e-5, 10.0) == (DISCARD, pytest.approx(1e-5))
        assert step(5e-5, 1e-5) == (ERROR, pytest.approx(1e-5))
        assert step(1e-5, 1e-5) == (OK, pytest.approx(2e-5))
    finally:
        with contextlib.suppress(FMICallException):
            d.close()


# -- 2. call order: the standard's state machine ------------------------------------------------------
def _fn(d: Driver, name: str) -> Any:
    return getattr(d.fmu, name)


def test_exit_initialization_without_enter_is_an_error(inst: Driver) -> None:
    assert status_of(inst.fmu.exitInitializationMode) == ERROR
    assert any("exitinitializationmode" in m.lower() for m in errors(inst)), inst.messages
    inst.start(**SMALL)  # the instance is still usable
    inst.step(0.0, 1e-5)


def test_exit_initialization_twice_and_enter_after_exit_are_errors(inst: Driver) -> None:
    inst.start(**SMALL)
    assert status_of(inst.fmu.exitInitializationMode) == ERROR
    assert status_of(inst.fmu.enterInitializationMode) == ERROR
    assert any("enterinitializationmode" in m.lower() for m in errors(inst)), inst.messages
    inst.step(0.0, 1e-5)  # still in step mode


def test_calls_after_terminate_are_errors(inst: Driver) -> None:
    inst.start(**SMALL)
    inst.step(0.0, 1e-5)
    inst.fmu.terminate()
    before = len(errors(inst))
    assert status_of(inst.step, 1e-5, 1e-5) == ERROR
    assert status_of(inst.set, "mu", 0.25) == ERROR
    assert status_of(inst.fmu.exitInitializationMode) == ERROR
    assert len(errors(inst)) >= before + 3, inst.messages
    assert inst.get("mu") == 0.3  # outputs and values may still be read; nothing changed
    inst.fmu.reset()  # reset starts again
    inst.start(**SMALL)
    inst.step(0.0, 1e-5)


def test_fmi2_setup_experiment_after_initialisation_is_an_error(kind: tuple[str, int], inst: Driver) -> None:
    if kind[1] != 2:
        pytest.skip("FMI 2.0 only")
    inst.start(**SMALL)
    assert status_of(inst.fmu.setupExperiment, startTime=1.0) == ERROR
    assert any("SetupExperiment" in m for m in errors(inst)), inst.messages
    inst.step(0.0, 1e-5)  # the start time did not move


def test_fmi3_configuration_mode_only_from_instantiated(kind: tuple[str, int], inst: Driver) -> None:
    if kind[1] != 3:
        pytest.skip("FMI 3.0 only")
    assert status_of(inst.fmu.exitConfigurationMode) == ERROR  # without enter
    assert any("fmi3ExitConfigurationMode" in m for m in errors(inst)), inst.messages
    inst.fmu.enterConfigurationMode()
    inst.set("nx", 30)
    inst.set("nz", 20)
    inst.fmu.exitConfigurationMode()
    inst.fmu.enterInitializationMode()
    inst.fmu.exitInitializationMode()
    assert status_of(inst.fmu.enterConfigurationMode) == ERROR  # after initialisation
    assert any("fmi3EnterConfigurationMode" in m for m in errors(inst)), inst.messages
    inst.step(0.0, 1e-5)
    assert inst.get("nx") == 30


# -- 8. instantiation token ------------------------------------------------------------------------
def test_a_wrong_guid_or_instantiation_token_gives_no_instance(kind: tuple[str, int], fmu_dir: Path) -> None:
    wrong = "{00000000-0000-0000-0000-000000000000}"
    messages: list[tuple[int, str]] = []
    with pytest.raises(Exception, match=r"Failed to instantiate"):
        Driver(kind[1], fmu_dir, name="wrong", messages=messages, guid=wrong)
    text = "\n".join(m for _, m in messages)
    assert wrong in text and "does not match this FMU's" in text, messages
    assert all(status == ERROR for status, _ in messages)


# -- 6. serialised states ----------------------------------------------------------------------------
def _serialize(d: Driver) -> bytes:
    fmu = d.fmu
    state = fmu.getFMUstate() if d.version == 2 else fmu.getFMUState()
    blob = bytes(fmu.serializeFMUstate(state) if d.version == 2 else fmu.serializeFMUState(state))
    (fmu.freeFMUstate if d.version == 2 else fmu.freeFMUState)(state)
    return blob


def _restore_status(d: Driver, blob: bytes) -> int:
    """Status of deserialising ``blob`` and setting it (the first that is not OK)."""
    fmu = d.fmu
    try:
        state = fmu.deSerializeFMUstate(blob) if d.version == 2 else fmu.deserializeFMUState(blob)
    except FMICallException as exc:
        return int(exc.status)
    try:
        status = status_of(fmu.setFMUstate if d.version == 2 else fmu.setFMUState, state)
    finally:
        (fmu.freeFMUstate if d.version == 2 else fmu.freeFMUState)(state)
    return status


def test_corrupted_states_are_refused(inst: Driver) -> None:
    import numpy as np

    inst.start(**SMALL)
    for k in range(3):
        inst.step(k * 1e-5, 1e-5)
    blob = _serialize(inst)
    rng = np.random.default_rng(21)
    positions = sorted(rng.choice(len(blob), size=40, replace=False).tolist())
    accepted = []
    for i, pos in enumerate(positions):
        corrupted = bytearray(blob)
        corrupted[pos] ^= 1 << (i % 8)
        if _restore_status(inst, bytes(corrupted)) == OK:
            accepted.append(pos)
    assert accepted == [], f"{len(accepted)} of 40 corrupted states were accepted (bytes {accepted})"
    assert any("corrupt" in m or "not a" in m for m in errors(inst)), inst.messages
    assert _restore_status(inst, blob) == OK  # the intact state still restores, and the instance goes on
    inst.step(3e-5, 1e-5)


def test_a_state_of_another_fmu_is_refused(kind: tuple[str, int], inst: Driver, request: pytest.FixtureRequest) -> None:
    family, version = kind
    other_family = "native" if family == "python" else "python"
    for foreign_family, foreign_version in ((family, 5 - version), (other_family, version)):
        dirs = request.getfixturevalue("unzipped" if foreign_family == "python" else "native_dirs")
        other = Driver(foreign_version, Path(dirs[foreign_version]), name="other")
        try:
            other.start(**SMALL)
            other.step(0.0, 1e-5)
            blob = _serialize(other)
        finally:
            with contextlib.suppress(FMICallException):
                other.close()
        assert _restore_status(inst, blob) == ERROR, (foreign_family, foreign_version)
    inst.start(**SMALL)
    inst.step(0.0, 1e-5)


# -- 7. model descriptions -----------------------------------------------------------------------------
def test_model_description_limits_tool_and_date(fmu_dir: Path, kind: tuple[str, int]) -> None:
    from datetime import datetime
    from xml.etree import ElementTree

    from fmu.slave_support import model_version
    from fmu.variables import BELOW_ONE, POSITIVE_MINIMUM

    root = ElementTree.parse(fmu_dir / "modelDescription.xml").getroot()
    assert root.attrib["generationTool"].startswith(f"squeal {model_version()} ")
    datetime.strptime(root.attrib["generationDateAndTime"], "%Y-%m-%dT%H:%M:%SZ")
    cs = root.find("CoSimulation")
    assert cs is not None and "fixedInternalStep" not in cs.attrib  # not an FMI 3.0 attribute
    limits = {e.attrib["name"]: e.attrib for e in root.iter() if "name" in e.attrib and e.tag != "Unit"}
    limits = {n: (a if "min" in a or "max" in a else {}) for n, a in limits.items()}
    if kind[1] == 2:
        for sv in root.iter("ScalarVariable"):
            limits[sv.attrib["name"]] = next(iter(sv)).attrib
    positive = ["disc_mass_kg", "disc_stiffness_n_per_m", "pad_mass_kg", "pad_inertia_kg_m2", "support_spacing_m"]
    positive += ["pad_length_m", "pad_width_m", "pad_thickness_m", "young_modulus_pa", "response_limit_m"]
    for name in positive:
        assert float(limits[name]["min"]) == POSITIVE_MINIMUM > 0, name
    for name in ("disc_damping_ratio", "pad_damping_ratio", "tilt_damping_ratio"):
        assert float(limits[name]["max"]) == BELOW_ONE < 1, name
        assert float(limits[name]["min"]) == 0.0


def test_young_modulus_with_a_field_file_is_an_error(inst: Driver, tmp_path: Path) -> None:
    import numpy as np

    path = tmp_path / "field.csv"
    np.savetxt(path, np.full((20, 30), 3e9), delimiter=",")
    inst.setup(**SMALL, field_file=str(path), young_modulus_pa=2e9)
    assert status_of(inst.fmu.exitInitializationMode) == ERROR
    assert any("field_file: cannot be combined with young_modulus_pa" in m for m in errors(inst)), inst.messages


# -- 9. huge grids ------------------------------------------------------------------------------------
def test_a_grid_beyond_the_declared_maximum_is_an_error(inst: Driver) -> None:
    from fmu.variables import MAX_CELLS

    inst.setup(nx=100000, nz=100000)
    assert status_of(inst.fmu.exitInitializationMode) == ERROR
    message = f"nx * nz = 100000 * 100000 = 10000000000 cells exceed the FMUs' maximum of {MAX_CELLS}"
    assert any(message in m for m in errors(inst)), inst.messages
