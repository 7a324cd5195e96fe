"""The static equilibria a transient needs per hold: solved in batches, warm-started, the same numbers.

A ramped transient stopped at its first peak measures its envelope against the equilibrium of
each hold's ``mu`` (spec section 15); those equilibria are solved a chunk of holds at a time
(one cold solve per hold made such a run 22 times slower than without the stop), and
:meth:`TransientSystem.static_equilibrium` warm-started from a nearby equilibrium (an FMU
master's next step) gives :func:`squeal_model.solve_equilibrium_batch`'s numbers.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pytest

import squeal_model.contact as contact
from squeal_model import NoContactError, make_params, solve_equilibrium_batch
from squeal_model.field_source import PatchField
from squeal_model.fields import column_stiffness
from squeal_model.transient import (
    PiecewiseLinear,
    TransientSystem,
    _equilibrium_disc,
    _HoldEquilibria,
    _holds,
    transient,
)

PAPER = make_params("paper")


def _count_cold_solves(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count the cold equilibrium solves (each starts from the mean field's run)."""
    calls = [0]
    original = contact._mean_field_run

    def counted(*args: Any, **kwargs: Any) -> tuple[int, int]:
        calls[0] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(contact, "_mean_field_run", counted)
    return calls


def test_a_ramped_run_stopped_at_its_first_peak_solves_its_holds_equilibria_in_batches(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = _count_cold_solves(monkeypatch)
    r = transient(PAPER, mu=0.25, mu_ramp=[(0.004, 0.26)], duration_s=0.004, stop_at_first_peak=True, name_branch=False)
    assert not r.stopped_at_first_peak and r.duration_s == 0.004
    assert calls[0] <= 10, calls[0]  # was one per hold: 2000 holds of 2 us


def test_hold_equilibria_are_those_of_each_hold_alone() -> None:
    system = TransientSystem(PAPER)
    mu = PiecewiseLinear.make("mu", 0.25, [(2e-3, 0.33)])
    u = PiecewiseLinear.make("u", PAPER.support_displacement_m, [(2e-3, 1.5 * PAPER.support_displacement_m)])
    holds = _holds([mu, u], 2e-3, 2e-6)
    assert len(holds) > 1000  # two chunks and part of a third
    batched = _HoldEquilibria(system, holds)
    for k in (0, 1, 137, 511, 512, 513, len(holds) - 1):
        alone = _equilibrium_disc(system, [holds[k][2][0]], [holds[k][2][1]])[0]
        assert batched[k] == alone  # the same number: a batch solves each sample as alone


def test_a_chunk_with_a_hold_without_contact_is_solved_hold_by_hold(monkeypatch: pytest.MonkeyPatch) -> None:
    """The error of a hold the run never reaches does not stop the run: holds ahead are solved one by one."""
    system = TransientSystem(PAPER)
    holds = [(k * 1e-6, (k + 1) * 1e-6, [0.25 + 1e-5 * k, PAPER.support_displacement_m]) for k in range(600)]
    original = _equilibrium_disc
    bad = 300  # a hold whose equilibrium fails

    def failing(system: TransientSystem, mus: Any, us: Any) -> np.ndarray:
        if any(m == holds[bad][2][0] for m in mus):
            raise NoContactError("no consistent contact (test)")
        return original(system, mus, us)

    monkeypatch.setattr(sys.modules["squeal_model.transient"], "_equilibrium_disc", failing)  # the module
    batched = _HoldEquilibria(system, holds)
    assert batched[0] == original(system, [0.25], [PAPER.support_displacement_m])[0]
    assert batched[bad - 1] == original(system, [holds[bad - 1][2][0]], [PAPER.support_displacement_m])[0]
    with pytest.raises(NoContactError):
        batched[bad]


@pytest.mark.parametrize("field", [False, True], ids=["homogeneous", "patch field"])
def test_a_warm_started_equilibrium_is_the_cold_one(field: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    params = make_params("paper", {"chamfer_leading_m": 2e-3, "slot_width_m": 3e-3, "slot_position_m": 4e-3})
    E = PatchField(sigma_pa=400e6, patch_m=1.5e-3, seed=3).modulus(params) if field else None
    k = None if E is None else column_stiffness(params, E)
    system = TransientSystem(params, k)
    u0 = params.support_displacement_m
    near = system.static_equilibrium(0.1, u0)
    calls = _count_cold_solves(monkeypatch)
    for mu, u in [(0.1 + 0.005 * i, u0 * (1 + 0.01 * i)) for i in range(80)]:
        warm = system.static_equilibrium(mu, u, near=near)
        cold = solve_equilibrium_batch(
            params.with_displacement(u), system.k_full[None, :] if k is None else k[None, :], mu
        )
        for name in ("q", "start", "stop", "stiffness", "normal_force_n", "mu"):
            assert np.array_equal(getattr(warm, name), getattr(cold, name)), (mu, name)
        near = warm
    assert calls[0] == 80  # the cold solves of the reference only
