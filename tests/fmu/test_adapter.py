"""The unit behind both slaves, without FMI (marker ``fmu``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from fmu.adapter import FmuStateError, SquealUnit
from fmu.variables import FMI3_ARRAYS, VARIABLES, markdown_table
from squeal_model import InvalidParameterError, analyse, make_params, mass_diagonal

pytestmark = pytest.mark.fmu


def _unit(**values: object) -> SquealUnit:
    unit = SquealUnit()
    for name, value in {"nx": 30, "nz": 20, **values}.items():
        unit.set(name, value)
    unit.initialise()
    return unit


def test_time_response_is_the_exact_linearised_solution() -> None:
    unit = _unit(mu=0.29, initial_disc_displacement_m=3e-6, response_model="linear")
    params = make_params("paper", {"nx": 30, "nz": 20})
    K = analyse(params, mu=0.29).equilibrium.stiffness
    m = mass_diagonal(params)
    # an independent form of the same system: M q'' + K q = 0, q(0) = (d0, 0, 0), q'(0) = 0
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(1 / m) @ K, np.zeros((3, 3))]])
    x0 = np.array([3e-6, 0, 0, 0, 0, 0])
    t = 0.0
    for dt in (1e-4, 2.5e-5, 1e-4, 3e-4):
        unit.step(t, dt)
        t += dt
    want = expm(A * t) @ x0
    got = [unit.get(n) for n in ("disc_displacement_m", "pad_displacement_m", "pad_rotation_rad")]
    np.testing.assert_allclose(got, want[:3], rtol=1e-9, atol=1e-9 * np.abs(want[:3]).max())
    assert unit.time == pytest.approx(t)


def test_relinearises_when_an_input_changes() -> None:
    unit = _unit(mu=0.2)
    f_before = unit.get("mode1_frequency_hz")
    unit.set("mu", 0.5)
    assert unit.get("mode1_frequency_hz") == f_before  # outputs change at the next step
    unit.step(0.0, 1e-4)
    params = make_params("paper", {"nx": 30, "nz": 20})
    assert unit.get("mode1_frequency_hz") == analyse(params, mu=0.5).modes[0].frequency_hz


def test_snapshot_is_json_and_restores() -> None:
    unit = _unit(mu=0.3, field_sigma_pa=400e6, field_seed=4)
    unit.step(0.0, 1e-4)
    state = json.loads(json.dumps(unit.snapshot()))
    unit.step(1e-4, 1e-4)
    after = unit.snapshot()
    unit.restore(state)
    unit.step(1e-4, 1e-4)
    assert unit.snapshot() == after


def test_unset_parameters_follow_the_preset() -> None:
    unit = SquealUnit()
    assert unit.get("pad_inertia_kg_m2") == make_params("paper").pad_inertia_kg_m2
    unit.set("preset", "paper-as-printed")
    assert unit.get("pad_inertia_kg_m2") == make_params("paper-as-printed").pad_inertia_kg_m2
    unit.set("pad_inertia_kg_m2", 2e-5)
    assert unit.get("pad_inertia_kg_m2") == 2e-5


def test_conflicting_and_invalid_field_settings_name_the_parameter() -> None:
    with pytest.raises(InvalidParameterError, match="field_file: cannot be combined with field_sigma_pa"):
        _unit(field_file="x.npy", field_sigma_pa=1e8)
    with pytest.raises(InvalidParameterError, match="field_seed: must be a whole number >= 0, got -1"):
        _unit(field_sigma_pa=1e8, field_seed=-1)
    with pytest.raises(InvalidParameterError, match="sigma_pa"):
        _unit(field_sigma_pa=-1e8)
    unit = SquealUnit()
    with pytest.raises(FmuStateError, match="doStep before initialisation ended"):
        unit.step(0.0, 1e-4)
    unit = _unit()
    with pytest.raises(FmuStateError, match="step size must be finite and > 0"):
        unit.step(0.0, -1.0)


def test_variable_table_covers_the_model_parameters() -> None:
    names = [v.name for v in VARIABLES]
    assert len(names) == len(set(names))
    for name in make_params("paper").names():
        assert name in names
    table = markdown_table()
    for v in (*VARIABLES, *FMI3_ARRAYS):
        assert f"`{v.name}`" in table
    docs = Path(__file__).resolve().parents[2] / "docs" / "fmu.md"
    assert table in docs.read_text(encoding="utf-8"), "docs/fmu.md: paste fmu.variables.markdown_table()"


def test_cli_build_error_is_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from squeal_model.cli import main

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert main(["fmu", "build", "--out", str(blocker)]) == 2
    assert capsys.readouterr().err == f"squeal: error: cannot create the output folder '{blocker}': File exists\n"


def test_damping_parameters_reach_the_outputs_and_the_time_response() -> None:
    """Spec section 10 through the FMU: the modes are the core's damped modes, the response decays."""
    ratios = {"disc_damping_ratio": 0.01, "pad_damping_ratio": 0.01, "tilt_damping_ratio": 0.01}
    unit = _unit(mu=0.1, initial_disc_displacement_m=3e-6, response_model="linear", **ratios)
    params = make_params("paper", {"nx": 30, "nz": 20, **ratios})
    a = analyse(params, mu=0.1)
    assert unit.get("mode1_growth_rate_per_s") == a.modes[0].growth_rate_per_s < 0
    m = mass_diagonal(params)
    K = a.equilibrium.stiffness
    c = [2 * 0.01 * np.sqrt(params.disc_stiffness_n_per_m * m[0])]
    kh = params.homogeneous_column_stiffness_n_per_m
    x1, x2 = params.support_arms_m
    k1, k2 = params.support_stiffness_1_n_per_m, params.support_stiffness_2_n_per_m
    c.append(2 * 0.01 * np.sqrt((k1 + k2 + kh * params.nx) * m[1]))
    c.append(2 * 0.01 * np.sqrt((k1 * x1**2 + k2 * x2**2 + kh * np.sum(params.column_x_m**2)) * m[2]))
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.diag(1 / m) @ K, -np.diag(np.array(c) / m)]])
    x0 = np.array([3e-6, 0, 0, 0, 0, 0])
    unit.step(0.0, 0.02)
    want = expm(A * 0.02) @ x0
    got = [unit.get(n) for n in ("disc_displacement_m", "pad_displacement_m", "pad_rotation_rad")]
    np.testing.assert_allclose(got, want[:3], rtol=1e-8, atol=1e-9 * np.abs(want[:3]).max())
    assert np.abs(got[0]) < 0.5 * 3e-6  # 0.02 s of 1 % damping at 4.4 kHz decays the disc


def test_geometry_parameters_reach_the_outputs() -> None:
    """Spec section 12 through the FMU: a chamfer and a slot change the equilibrium as in the core."""
    geometry = {"chamfer_leading_m": 2e-3, "slot_width_m": 3e-3, "slot_position_m": 4e-3}
    unit = _unit(mu=0.3, **geometry)
    a = analyse(make_params("paper", {"nx": 30, "nz": 20, **geometry}), mu=0.3)
    plain = analyse(make_params("paper", {"nx": 30, "nz": 20}), mu=0.3)
    assert unit.get("contact_length_m") == a.equilibrium.contact_length_m < plain.equilibrium.contact_length_m
    assert unit.get("max_pressure_pa") == a.equilibrium.max_pressure_pa


@pytest.mark.parametrize("name", ["chamfer_leading_m", "chamfer_trailing_m", "slot_width_m"])
def test_bad_geometry_is_an_error_naming_it(name: str) -> None:
    unit = SquealUnit()
    unit.set(name, -1e-3)
    with pytest.raises(InvalidParameterError, match=name):
        unit.initialise()


@pytest.mark.parametrize("value", [-0.1, 1.0, float("nan")])
def test_bad_damping_ratio_is_an_error_naming_it(value: float) -> None:
    unit = SquealUnit()
    unit.set("disc_damping_ratio", value)
    with pytest.raises(InvalidParameterError, match="disc_damping_ratio"):
        unit.initialise()
