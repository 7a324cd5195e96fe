"""The nonlinear time response of the pythonfmu FMUs (spec section 15, issue 25).

The FMUs' ``response_model = 'nonlinear'`` (the default) steps the core's transient
(:func:`squeal_model.transient.advance_transient`) with the master's inputs held over each
step. Checked here against ``squeal transient`` (:func:`squeal_model.transient.transient`),
along a friction ramp against the modes' lock-in window, through FMU state restarts and on
the failure path.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException

from fmu.adapter import ResponseOverflowError, SquealUnit
from fmu.slave_support import StepFailure, classify
from fmu.variables import TRANSIENT_VARIABLES, value_references
from squeal_model import InvalidParameterError, make_params
from squeal_model.transient import TransientState, transient

from .conftest import Driver
from .transient_support import check_growth_under_a_friction_ramp, check_state_restarts_exactly

pytestmark = pytest.mark.fmu

PAPER = make_params("paper")
DT = 1e-5
DISCARD = 2


@pytest.fixture(scope="module")
def core_run() -> Any:
    """``squeal transient``'s run: paper, mu = 0.3, the default 1e-9 m perturbation, 25 ms at 100 kHz."""
    return transient(PAPER, mu=0.3, duration_s=0.025, output_rate_hz=1 / DT, name_branch=False)


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_nonlinear_fmu_agrees_with_squeal_transient(fmu_paths: dict[int, Path], v: int, core_run: Any) -> None:
    names = ["disc_displacement_m", "disc_velocity_m_per_s", "contact_columns", "dynamic_contact_length_m"]
    names.append("dynamic_normal_force_n")
    result = simulate_fmu(
        str(fmu_paths[v]),
        stop_time=0.025,
        step_size=DT,
        output_interval=DT,
        start_values={"mu": 0.3, "initial_disc_displacement_m": core_run.perturbation_m},
        output=names,
    )
    assert result.size >= core_run.t_s.size >= 2499  # the core's series may stop a sample short of 25 ms
    result = result[: core_run.t_s.size]
    np.testing.assert_allclose(result["time"], core_run.t_s, rtol=0, atol=1e-12)
    peak = core_run.first_peak_disc_displacement_m
    assert 1.5e-7 < peak < 2.2e-7  # section 15's reference: 1.858e-7 m at 19.59 ms
    error = np.abs(result["disc_displacement_m"] - (core_run.q[:, 0] - core_run.y_d_eq_m))
    assert error.max() <= 1e-6 * peak, error.max()
    np.testing.assert_allclose(result["disc_velocity_m_per_s"], core_run.q_dot[:, 0], rtol=0, atol=1e-6 * 5e-3)
    assert np.array_equal(result["contact_columns"], core_run.contact_columns)
    np.testing.assert_allclose(result["dynamic_contact_length_m"], core_run.contact_length_m, rtol=1e-12)
    np.testing.assert_allclose(result["dynamic_normal_force_n"], core_run.normal_force_n, rtol=1e-9)
    assert result["contact_columns"].min() < core_run.equilibrium_contact_columns  # columns opened


@pytest.mark.parametrize("v", [2, 3], ids=["fmi2", "fmi3"])
def test_growth_under_a_friction_ramp_starts_where_the_modes_say(fmu_paths: dict[int, Path], v: int) -> None:
    check_growth_under_a_friction_ramp(fmu_paths[v], DT)


def test_nonlinear_state_restarts_exactly(driver: Driver) -> None:
    check_state_restarts_exactly(driver, DT)


def test_unknown_response_model_fails_initialisation(driver: Driver) -> None:
    driver.setup(response_model="quadratic")
    log = driver.initialisation_error()
    assert "response_model" in log and "'linear', 'nonlinear'" in log


def test_a_perturbation_that_opens_every_column_fails_initialisation(driver: Driver) -> None:
    driver.setup(initial_disc_displacement_m=-1e-3)
    assert "opens every column" in driver.initialisation_error()


def test_linear_response_model_keeps_the_equilibriums_contact(driver: Driver) -> None:
    driver.start(nx=30, nz=20, response_model="linear", initial_disc_displacement_m=1e-9)
    columns = driver.get("contact_columns")
    for k in range(20):
        driver.step(k * DT, DT)
    assert driver.get("contact_columns") == columns
    assert driver.get("dynamic_contact_length_m") == pytest.approx(driver.get("contact_length_m"), rel=1e-12)
    assert driver.get("disc_velocity_m_per_s") != 0.0
    force, static = driver.get("dynamic_normal_force_n"), driver.get("normal_force_n")
    assert force != static and force == pytest.approx(static, rel=1e-2)  # the linearised increment of a 1e-9 m motion


def test_mu_beyond_the_transients_range_is_discarded(driver: Driver) -> None:
    driver.start(nx=30, nz=20)
    driver.step(0.0, DT)
    before = driver.get("disc_displacement_m")
    driver.set("mu", 2.5)
    with pytest.raises(FMICallException) as info:
        driver.step(DT, DT)
    assert info.value.status == DISCARD
    assert "mu" in driver.log_text()
    assert driver.get("disc_displacement_m") == before
    driver.set("mu", 0.3)
    driver.step(DT, DT)


def test_a_non_finite_state_fails_the_step_and_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    unit = SquealUnit()
    for name, value in {"nx": 30, "nz": 20}.items():
        unit.set(name, value)
    unit.initialise()
    unit.step(0.0, DT)
    before = {n: unit.get(n) for n in ("disc_displacement_m", "disc_velocity_m_per_s", "contact_columns")}

    def poisoned(system: Any, state: Any, dt_s: float, **_: Any) -> Any:
        return TransientState(state.t_s + dt_s, np.full(6, math.nan), state.lo, state.hi)

    monkeypatch.setattr("fmu.adapter.advance_transient", poisoned)
    with pytest.raises(ResponseOverflowError, match="not finite") as info:
        unit.step(DT, DT)
    assert classify(info.value)[0] == StepFailure.DISCARD
    assert {n: unit.get(n) for n in before} == before and unit.time == DT
    monkeypatch.undo()
    unit.step(DT, DT)
    assert math.isfinite(unit.get("disc_displacement_m"))


def test_response_model_is_checked_by_the_unit() -> None:
    unit = SquealUnit()
    unit.set("response_model", 3)
    with pytest.raises(InvalidParameterError, match="response_model"):
        unit.initialise()


def test_transient_variables_follow_the_others_in_value_reference_order() -> None:
    for version in (2, 3):
        vr = value_references(version)
        last_other = max(k for n, k in vr.items() if n not in {v.name for v in TRANSIENT_VARIABLES})
        assert [vr[v.name] for v in TRANSIENT_VARIABLES] == list(
            range(last_other + 1, last_other + 1 + len(TRANSIENT_VARIABLES))
        )
