"""Both FMUs driven from C (``tests/fmu/c_harness``): dlopen, FMI calls, every status checked (marker ``fmu``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from squeal_model import column_stiffness, homogeneous_field, make_params

from .c_harness import ExtractedFmu, embedded_python_env, run_harness
from .test_fmu import REAL_OUTPUTS, assert_matches, expected_outputs

pytestmark = pytest.mark.fmu

SMALL = make_params("paper", {"nx": 30, "nz": 20})


def _set(fmu: ExtractedFmu, name: str, value: float | int) -> str:
    if name in ("nx", "nz"):
        return f"{'set_int' if fmu.version == 2 else 'set_uint64'} {fmu.vr(name)} {value}"
    return f"{'set_real' if fmu.version == 2 else 'set_float64'} {fmu.vr(name)} {value!r}"


def _get_reals(fmu: ExtractedFmu, names: list[str]) -> str:
    return f"{'get_real' if fmu.version == 2 else 'get_float64'} " + " ".join(str(fmu.vr(n)) for n in names)


def _start(fmu: ExtractedFmu, **values: float | int) -> list[str]:
    return ["instantiate", *(_set(fmu, n, v) for n, v in values.items()), "enter_init", "exit_init"]


def test_outputs_in_a_c_importer_match_the_library(c_harness: Path, unzipped: dict[int, Path], version: int) -> None:
    fmu = ExtractedFmu(unzipped[version])
    script = [
        *_start(fmu, nx=30, nz=20, mu=0.25),
        _get_reals(fmu, REAL_OUTPUTS),
        _set(fmu, "mu", 0.3),
        "do_step 0 1e-4",
        _get_reals(fmu, REAL_OUTPUTS),
        "terminate",
        "free",
    ]
    result = run_harness(c_harness, fmu, script)
    assert result.ok, result.describe()
    gets = [c for c in result.calls if c.call.startswith("get_")]
    for call, mu in zip(gets, (0.25, 0.3), strict=True):
        got = dict(zip(REAL_OUTPUTS, call.values, strict=True))
        want = {k: v for k, v in expected_outputs(SMALL, mu).items() if k in REAL_OUTPUTS}
        assert_matches(got, want, f"C importer, mu = {mu}")


@pytest.mark.parametrize("module", ["numpy", "scipy"])
def test_missing_module_fails_instantiation_with_a_message(
    c_harness: Path, unzipped: dict[int, Path], version: int, module: str, tmp_path: Path
) -> None:
    # a package of that name that cannot be imported, first on the embedded Python's path
    shadow = tmp_path / "shadow" / module
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text(f'raise ImportError("No module named {module!r}", name={module!r})\n')
    fmu = ExtractedFmu(unzipped[version])
    path = f"{tmp_path / 'shadow'}:{embedded_python_env()['PYTHONPATH']}"
    result = run_harness(c_harness, fmu, ["instantiate => error"], env={"PYTHONPATH": path})
    assert result.ok, result.describe()  # NULL instance, no crash (FMI 3.0 used to segfault here)
    text = result.log_text()
    assert f"cannot import {module!r}" in text and "needs numpy and scipy" in text, text
    assert f"Python {sys.version.split()[0]} with prefix {sys.base_prefix}" in text
    assert str(tmp_path / "shadow") in text  # sys.path as searched


def test_status_codes_in_a_c_importer(c_harness: Path, unzipped: dict[int, Path], version: int) -> None:
    fmu = ExtractedFmu(unzipped[version])
    real, outputs = ("set_real", "get_real") if version == 2 else ("set_float64", "get_float64")
    mu, force = fmu.vr("mu"), fmu.vr("normal_force_n")
    script = [
        *_start(fmu, nx=30, nz=20),
        "do_step 0 1e-4",
        f"{real} {fmu.vr('pad_mass_kg')} 0.5 => error",  # a fixed parameter after initialisation
        f"{outputs} {fmu.vr('pad_mass_kg')}",
        f"{real} {mu} -1",
        "do_step 1e-4 1e-4 => discard",  # no equilibrium: discarded, not terminated
        *(["get_terminated"] if version == 2 else []),
        f"{outputs} {force}",
        f"{real} {mu} 0.3",
        "do_step 1e-4 1e-4",  # the same step again
        "terminate",
        "free",
    ]
    result = run_harness(c_harness, fmu, script)
    assert result.ok, result.describe()
    calls = {c.line: c for c in result.calls}
    assert calls[8].values == [pytest.approx(SMALL.pad_mass_kg)]  # unchanged
    step = calls[10]
    if version == 2:
        assert calls[11].call == "get_terminated" and calls[11].values == [False]
    else:
        assert step.values[0] == 0 and step.values[2] == pytest.approx(1e-4)  # terminateSimulation, lastSuccessfulTime
    assert "pad_mass_kg is a parameter (variability fixed)" in result.log_text()
    assert "mu: friction coefficient must be finite and >= 0" in result.log_text()


def test_bad_parameter_is_an_error_of_exit_initialization_in_c(
    c_harness: Path, unzipped: dict[int, Path], version: int
) -> None:
    fmu = ExtractedFmu(unzipped[version])
    script = [
        "instantiate",
        _set(fmu, "disc_mass_kg", -1.0),
        "enter_init",
        "exit_init => error",
        "do_step 0 1e-4 => error",
        "free",
    ]
    result = run_harness(c_harness, fmu, script)
    assert result.ok, result.describe()
    assert "initialisation failed: disc_mass_kg: must be positive" in result.log_text()


def test_fmi3_value_counts_are_checked(c_harness: Path, unzipped: dict[int, Path]) -> None:
    fmu = ExtractedFmu(unzipped[3])
    nx, columns = fmu.vr("nx"), fmu.vr("column_stiffness_n_per_m")
    mu, force = fmu.vr("mu"), fmu.vr("normal_force_n")
    script = [
        *_start(fmu, nx=30, nz=20),
        f"get_float64 {mu} {force} n=5 => error",  # two scalars hold 2 values
        f"get_float64 {columns} n=30",  # the (nx) array
        f"get_float64 {columns} n=29 => error",
        f"get_uint64 {nx} n=2 => error",
        f"set_float64 {mu} 0.2 0.3 => error",
        f"get_float64 {mu}",
        "free",
    ]
    result = run_harness(c_harness, fmu, script)
    assert result.ok, result.describe()
    calls = {c.line: c for c in result.calls}
    np.testing.assert_allclose(calls[7].values, column_stiffness(SMALL, homogeneous_field(SMALL)), rtol=1e-12)
    assert calls[11].values == [pytest.approx(0.3)]  # unchanged by the rejected set
    assert "get_float64: the variables hold 2 values, but nValues = 5" in result.log_text()
