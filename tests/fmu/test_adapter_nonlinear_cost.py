"""The nonlinear FMU unit under a master that moves ``mu`` every step: cheap and with the same numbers.

Each step with a new ``mu`` analyses the new inputs (the outputs of :func:`squeal_model.analyse`);
the unit starts the equilibrium's active-set iteration from the last step's run instead of
solving it cold (a cold solve per step was most of a 10 us step's cost), and the numbers stay
those of ``analyse`` and of ``squeal transient`` (spec section 15).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import pytest

import squeal_model.contact as contact
from fmu.adapter import SquealUnit
from squeal_model import analyse, analyse_many, make_params, sweep
from squeal_model.transient import transient

pytestmark = pytest.mark.fmu

PAPER = make_params("paper")
DT = 1e-5
ANALYSIS_OUTPUTS = [
    *(f"mode{k}_{q}" for k in (1, 2, 3) for q in ("frequency_hz", "growth_rate_per_s", "damping_ratio")),
    "unstable",
    "max_growth_rate_per_s",
    "unstable_frequency_hz",
    "normal_force_n",
    "contact_length_m",
    "max_pressure_pa",
]


def _unit(mu: float, **values: Any) -> SquealUnit:
    unit = SquealUnit()
    for name, value in {"mu": mu, "initial_disc_displacement_m": 1e-9, **values}.items():
        unit.set(name, value)
    unit.initialise()
    return unit


def _expected(a: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, mode in enumerate(a.modes, start=1):
        out[f"mode{k}_frequency_hz"] = mode.frequency_hz
        out[f"mode{k}_growth_rate_per_s"] = mode.growth_rate_per_s
        out[f"mode{k}_damping_ratio"] = mode.damping_ratio
    unstable = [m for m in a.modes if m.unstable]
    out["unstable"] = bool(unstable)
    out["max_growth_rate_per_s"] = max(m.growth_rate_per_s for m in a.modes)
    out["unstable_frequency_hz"] = max(unstable, key=lambda m: m.growth_rate_per_s).frequency_hz if unstable else 0.0
    out["normal_force_n"] = a.equilibrium.normal_force_n
    out["contact_length_m"] = a.equilibrium.contact_length_m
    out["max_pressure_pa"] = a.equilibrium.max_pressure_pa
    return out


def test_a_step_with_a_new_mu_solves_no_equilibrium_cold(monkeypatch: pytest.MonkeyPatch) -> None:
    unit = _unit(0.25)
    calls = [0]
    original = contact._mean_field_run

    def counted(*args: Any, **kwargs: Any) -> tuple[int, int]:
        calls[0] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(contact, "_mean_field_run", counted)  # each cold solve starts from the mean field's run
    for k in range(100):
        unit.set("mu", 0.25 + 1e-4 * k)
        unit.step(k * DT, DT)
    assert calls[0] == 0  # was one per step


@pytest.mark.parametrize(
    "values",
    [
        {},
        {"field_sigma_pa": 400e6, "field_seed": 3},
        {"nx": 30, "nz": 20, "chamfer_leading_m": 2e-3, "slot_width_m": 3e-3, "slot_position_m": 4e-3},
        {"support_displacement_m": 2e-5, "disc_damping_ratio": 0.01, "response_model": "linear"},
    ],
    ids=["paper", "patch field", "chamfer and slot", "damped linear"],
)
def test_each_steps_analysis_outputs_are_analyses_numbers(values: dict[str, Any]) -> None:
    """Friction up and down across the lock-in window and the contact's changes: the same numbers, exactly."""
    unit = _unit(0.1, **values)
    params = unit._params
    assert params is not None
    params = params.with_displacement(float(unit.get("support_displacement_m")))
    mus = [*np.linspace(0.1, 0.6, 40), *np.linspace(0.6, 0.05, 25)]
    for k, mu in enumerate(mus):
        unit.set("mu", float(mu))
        unit.step(k * 1e-6, 1e-6)
        want = _expected(analyse(params, mu=float(mu), modulus_pa=unit._field))
        assert {n: unit.get(n) for n in ANALYSIS_OUTPUTS} == want, mu


@pytest.mark.parametrize("ramped", [False, True], ids=["mu 0.3, 25 ms", "mu 0.25 -> 0.32 over 50 ms"])
def test_the_stepped_transient_is_squeal_transients(ramped: bool) -> None:
    """10 us steps of the unit against the core's run whose holds are those steps (issue 25's two runs)."""
    duration = 0.05 if ramped else 0.025
    mu_a, mu_b = (0.25, 0.32) if ramped else (0.3, 0.3)
    ramp = [(duration, mu_b)] if ramped else None
    core = transient(
        PAPER, mu=mu_a, mu_ramp=ramp, duration_s=duration, output_rate_hz=1 / DT, ramp_step_s=DT, name_branch=False
    )
    n = round(duration / DT)
    edges = [duration * k / n for k in range(n + 1)]  # the core's holds
    mids = [float(np.interp(0.5 * (a + b), [0.0, duration], [mu_a, mu_b])) for a, b in itertools.pairwise(edges)]
    unit = _unit(mu_a)
    y, v = [unit.get("disc_displacement_m")], [unit.get("disc_velocity_m_per_s")]
    for k in range(n):
        unit.set("mu", mids[k])
        unit.step(edges[k], edges[k + 1] - edges[k])
        y.append(unit.get("disc_displacement_m"))
        v.append(unit.get("disc_velocity_m_per_s"))
    m = core.t_s.size
    assert m >= n  # the core's series may stop a sample short of the end
    y_eq = np.array([a.equilibrium.q[0] for a in analyse_many(PAPER, [mu_a, *mids])])  # each step's inputs
    peak = core.first_peak_disc_displacement_m
    assert peak > 1e-7  # it grew to where columns open
    error = np.abs((np.array(y) + y_eq)[:m] - core.q[:, 0])
    print(f"largest disc displacement error / first peak: {error.max() / peak:.2e}")
    assert error.max() <= 1e-6 * peak, error.max() / peak
    np.testing.assert_allclose(np.array(v)[:m], core.q_dot[:, 0], rtol=0, atol=1e-6 * core.peak_disc_velocity_m_per_s)
    assert core.min_contact_columns < core.equilibrium_contact_columns  # kinks were crossed


def test_the_analysis_outputs_at_the_lock_in_windows_edges_are_analyses_numbers() -> None:
    """Where two modes coalesce the eigenvalues are most sensitive: still the same numbers as analyse."""
    windows = sweep(PAPER, np.round(np.arange(0.2, 0.45, 1e-3), 6)).lock_in
    assert windows
    mus = [w_edge + 1e-6 * k for w in windows for w_edge in (w.mu_start, w.mu_end) for k in range(-15, 16)]
    unit = _unit(mus[0])
    for k, mu in enumerate(mus):
        unit.set("mu", float(mu))
        unit.step(k * 1e-6, 1e-6)
        assert {n: unit.get(n) for n in ANALYSIS_OUTPUTS} == _expected(analyse(PAPER, mu=float(mu))), mu
