"""Accuracy of the transient against the reference integrator of spec section 15.

Until the first envelope peak the disc displacement must lie within 1e-6 of that peak of
scipy's DOP853 at rtol 1e-10 on the same equations (tests/model/transient_reference.py).
The fast cases use a 30 x 20 grid (kinks are ten times rarer, so the reference is
affordable); the paper's 300 x 200 pad is the slow case.
"""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import column_stiffness, homogeneous_field, make_params, sample_cell_modulus
from squeal_model.params import ModelParams
from squeal_model.transient import transient

from .transient_reference import reference_transient

SMALL = make_params("paper", {"nx": 30, "nz": 20})


def _check(params: ModelParams, E: np.ndarray | None, mu: float, perturbation: float, max_s: float) -> None:
    k = column_stiffness(params, homogeneous_field(params) if E is None else E)
    r = transient(
        params,
        mu=mu,
        duration_s=max_s,
        column_stiffness=k,
        perturbation_m=perturbation,
        stop_at_first_peak=True,
        name_branch=False,
    )
    assert r.first_peak_disc_displacement_m > 2 * perturbation  # it grew
    until = r.t_s <= r.first_peak_time_s
    q_eq = r.q[0].copy()
    q_eq[0] = r.y_d_eq_m
    ref = reference_transient(params, k, q_eq, r.q[0], r.t_s[until], mu=mu)
    error = np.abs(ref[:, 0] - r.q[until, 0]).max()
    assert error <= 1e-6 * r.first_peak_disc_displacement_m, (error, r.first_peak_disc_displacement_m)
    assert r.min_contact_columns < r.equilibrium_contact_columns  # the kinks were exercised


def test_undamped_small_grid() -> None:
    _check(SMALL, None, 0.3, 1e-8, 0.05)


def test_damped_small_grid() -> None:
    p = SMALL.replace(disc_damping_ratio=0.005, pad_damping_ratio=0.002, tilt_damping_ratio=0.002)
    _check(p, None, 0.3, 1e-8, 0.08)


def test_patch_field_small_grid() -> None:
    rng = np.random.default_rng(np.random.SeedSequence(1))  # unstable at mu = 0.3 (426 1/s)
    E = sample_cell_modulus(SMALL, 500e6, 1.5e-3, rng)
    _check(SMALL, E, 0.3, 1e-8, 0.08)


def test_chamfered_small_grid() -> None:
    p = SMALL.replace(chamfer_trailing_m=1e-3)  # the trailing column removed; still unstable (447 1/s)
    assert not p.spring_columns[-1]
    _check(p, None, 0.3, 1e-8, 0.08)


@pytest.mark.slow
def test_undamped_paper_pad_to_its_first_peak() -> None:
    _check(make_params("paper"), None, 0.3, 1e-9, 0.03)


@pytest.mark.slow
def test_ramps_of_mu_and_u_converge_at_second_order_in_the_hold() -> None:
    """A ramped mu(t) and u(t) are held at their midpoint over each interval (the exponential
    midpoint rule): the error against the reference on the true ramps falls as the square of
    the interval, and at the default 2 us it is a few 1e-6 of the motion."""
    p = SMALL
    k = column_stiffness(p, homogeneous_field(p))
    u0 = p.support_displacement_m
    errors = []
    for step in (2e-6, 1e-5):
        r = transient(
            p,
            mu=0.29,
            mu_ramp=[(0.02, 0.31)],
            support_displacement_ramp=[(0.02, 1.1 * u0)],
            duration_s=0.02,
            perturbation_m=1e-8,
            name_branch=False,
            ramp_step_s=step,
        )
        q_eq = r.q[0].copy()
        q_eq[0] = r.y_d_eq_m
        ref = reference_transient(
            p,
            k,
            q_eq,
            r.q[0],
            r.t_s,
            mu=lambda t: 0.29 + 0.02 * min(t, 0.02) / 0.02,
            u=lambda t: u0 * (1 + 0.1 * min(t, 0.02) / 0.02),
        )
        motion = np.abs(ref[:, 0] - ref[0, 0]).max()
        errors.append(np.abs(ref[:, 0] - r.q[:, 0]).max() / motion)
    assert errors[0] < 1e-5
    assert errors[1] / errors[0] == pytest.approx(25, rel=0.3)  # (1e-5 / 2e-6)^2


@pytest.mark.slow
def test_full_separation_and_recontact_small_grid() -> None:
    """A 3 um push separates the pad completely (every column open) and it comes back: no special
    case in the equations (spec section 15). The contact sweeps the whole pad every cycle here, and
    DOP853 itself strays: at rtol 1e-10 it is 8e-5 of the motion from its own rtol 1e-12 run, and
    rtol 1e-13 moves it by 4e-6 more. Against rtol 1e-12 ours agrees to 1.5e-6; the test holds it
    to 1e-5, the reference's own spread."""
    k = column_stiffness(SMALL, homogeneous_field(SMALL))
    r = transient(SMALL, mu=0.3, duration_s=0.005, column_stiffness=k, perturbation_m=3e-6, name_branch=False)
    assert r.separated and r.min_contact_columns == 0
    assert r.contact_columns[-500:].max() > 0  # back in contact
    q_eq = r.q[0].copy()
    q_eq[0] = r.y_d_eq_m
    ref = reference_transient(SMALL, k, q_eq, r.q[0], r.t_s, mu=0.3, rtol=1e-12)
    motion = np.abs(ref[:, 0] - r.y_d_eq_m).max()
    assert np.abs(ref[:, 0] - r.q[:, 0]).max() <= 1e-5 * motion
