"""The nonlinear transient of spec section 15: its reference numbers, its summary and its bad input.

The reference numbers come from an independent implementation (spec section 15), quoted
there to 3 or 4 significant digits: each tolerance below is half a unit of the last digit
quoted (so the test checks every digit the reference gives), except the peak amplitudes at
4 digits, held to 1e-3: ours are exact extrema, and a peak read off a sampled series lies
below the true one by up to ``(pi f / R)^2 / 2`` (4e-4 at 4.4 kHz sampled at 500 kHz).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from squeal_model import InvalidParameterError, NoContactError, make_params
from squeal_model.transient import (
    MAX_DURATION_S,
    TransientSystem,
    advance_transient,
    dominant_frequency,
    first_peak,
    transient,
)

PAPER = make_params("paper")


@pytest.fixture(scope="module")
def mu03() -> object:
    return transient(PAPER, mu=0.3, duration_s=0.025)


def test_paper_mu_0_3_default_perturbation_matches_the_reference(mu03: object) -> None:
    r = mu03
    assert r.equilibrium_contact_columns == 276
    assert r.cea_growth_rate_per_s == pytest.approx(337.9, abs=0.05)
    assert r.growth_rate_fit_per_s == pytest.approx(301, abs=0.5)  # "about 301 1/s"
    assert r.first_peak_disc_displacement_m == pytest.approx(1.858e-7, rel=1e-3)
    assert r.first_peak_time_s == pytest.approx(19.59e-3, abs=0.005e-3)
    assert r.min_contact_columns == 223
    assert not r.separated
    assert r.peak_disc_velocity_m_per_s == pytest.approx(5.0e-3, abs=0.05e-3)
    # the disc of the lock-in pair at the modes' frequency (4339 Hz): the unstable branch squeals
    assert r.dominant_frequency_hz == pytest.approx(r.cea_frequency_hz[1], rel=0.01)
    assert r.dominant_branch in {"disc", "pad_tilt", "pad_translation"}
    # the envelope falls again after the first peak (a beating limit state)
    after = r.extreme_t_s > r.first_peak_time_s
    assert r.envelope_m[after].min() < 0.5 * r.first_peak_disc_displacement_m


def test_a_perturbation_far_below_the_last_columns_compression_grows_at_the_modes_rate() -> None:
    r = transient(PAPER, mu=0.3, duration_s=0.1, perturbation_m=1e-13, stop_at_first_peak=True, name_branch=False)
    assert r.linear_growth_rate_fit_per_s is not None
    assert r.linear_growth_rate_fit_per_s == pytest.approx(r.cea_growth_rate_per_s, rel=0.01)
    assert r.linear_growth_rate_fit_per_s == pytest.approx(337.9, rel=0.01)
    # it saturates where the default perturbation does
    assert r.first_peak_disc_displacement_m == pytest.approx(1.86e-7, rel=0.01)
    # the default perturbation opens the last column at once: no linear phase to fit
    default = transient(PAPER, mu=0.3, duration_s=0.002, name_branch=False)
    assert default.first_kink_time_s is not None and default.first_kink_time_s < 1e-3


def test_a_stable_mu_stays_at_the_perturbation() -> None:
    r = transient(PAPER, mu=0.25, duration_s=0.025, name_branch=False)
    deviation = np.abs(r.q[:, 0] - r.y_d_eq_m)
    assert deviation.max() < 1.2e-9  # the perturbation's 1e-9 m, beating between the modes
    assert r.growth_rate_fit_per_s is None
    assert r.cea_growth_rate_per_s == 0.0
    assert r.min_contact_columns == r.equilibrium_contact_columns == 300


def test_disc_damping_lowers_and_delays_the_first_peak() -> None:
    r = transient(
        PAPER.replace(disc_damping_ratio=0.01), mu=0.3, duration_s=0.05, stop_at_first_peak=True, name_branch=False
    )
    assert r.first_peak_disc_displacement_m == pytest.approx(1.08e-7, abs=0.005e-7)
    assert r.first_peak_time_s == pytest.approx(27.5e-3, abs=0.05e-3)


def test_a_weak_instability_saturates_low() -> None:
    r = transient(PAPER, mu=0.2835, duration_s=0.1, stop_at_first_peak=True, name_branch=False)
    assert r.cea_growth_rate_per_s == pytest.approx(96.6, abs=0.05)
    assert r.equilibrium_contact_columns == 285
    assert r.first_peak_disc_displacement_m == pytest.approx(1.772e-8, rel=1e-3)
    assert r.first_peak_time_s == pytest.approx(40.97e-3, abs=0.005e-3)
    assert r.peak_disc_velocity_m_per_s == pytest.approx(4.955e-4, abs=0.0005e-4)
    assert r.min_contact_columns >= 278
    assert r.stopped_at_first_peak
    # the fit band (10x the perturbation to a tenth of the peak) is empty here
    assert r.growth_rate_fit_per_s is None


def test_series_and_summary_are_consistent(mu03: object) -> None:
    r = mu03
    n = r.t_s.size
    assert n == 2501 and r.t_s[-1] == pytest.approx(0.025)
    assert r.q.shape == r.q_dot.shape == (n, 3)
    assert np.all(r.contact_columns >= r.min_contact_columns)
    assert np.allclose(r.contact_length_m, r.contact_columns * PAPER.dx_m)
    # the exact velocity peak bounds the sampled one, and is reached to within the sampling
    sampled = np.abs(r.q_dot[:, 0]).max()
    assert sampled <= r.peak_disc_velocity_m_per_s * (1 + 1e-12)
    assert sampled >= 0.95 * r.peak_disc_velocity_m_per_s
    # normal force: the static one at t = 0, and N = sum over the contact of k_j delta_j
    k = PAPER.homogeneous_column_stiffness_n_per_m
    i = n // 2
    delta = r.q[i, 0] - r.q[i, 1] - PAPER.column_x_m * r.q[i, 2]
    assert r.normal_force_n[i] == pytest.approx(k * delta[delta > 0].sum(), rel=1e-9)
    assert int(np.count_nonzero(delta > 0)) == r.contact_columns[i]
    s = r.summary()
    for key in (
        "growth_rate_fit_per_s",
        "cea_growth_rate_per_s",
        "first_peak_disc_displacement_m",
        "first_peak_time_s",
        "peak_disc_velocity_m_per_s",
        "rms_disc_velocity_m_per_s",
        "min_contact_columns",
        "equilibrium_contact_columns",
        "separated",
        "dominant_frequency_hz",
        "duration_s",
    ):
        assert key in s


def test_advancing_in_steps_is_the_same_as_one_run() -> None:
    system = TransientSystem(PAPER)
    u = PAPER.support_displacement_m
    start = system.initial_state(0.3, u, 1e-8)
    once = advance_transient(system, start, 0.01, mu=0.3, support_displacement_m=u)
    state = start
    for _ in range(100):
        state = advance_transient(system, state, 1e-4, mu=0.3, support_displacement_m=u)
    assert state.t_s == pytest.approx(0.01)
    assert (state.lo, state.hi) == (once.lo, once.hi)
    scale = np.abs(once.z[:3] - start.z[:3]).max()
    assert np.abs(state.z[:3] - once.z[:3]).max() <= 1e-9 * scale
    # and a recorded run passes through the same state
    r = transient(PAPER, mu=0.3, duration_s=0.01, perturbation_m=1e-8, name_branch=False)
    assert np.abs(r.q[-1] - once.z[:3]).max() <= 1e-9 * scale


def test_first_peak_and_frequency_helpers() -> None:
    t = np.arange(6.0)
    assert first_peak(t, np.array([1.0, 2.0, 3.0, 2.0, 1.4, 5.0])) == (2, True)
    assert first_peak(t, np.array([1.0, 2.0, 3.0, 2.0, 1.6, 1.7])) == (2, False)
    ts = np.arange(4000) / 1e5
    f = dominant_frequency(ts, np.sin(2 * math.pi * 4338.6 * ts))
    assert f == pytest.approx(4338.6, rel=1e-3)


def test_a_support_displacement_ramp_moves_the_equilibrium() -> None:
    u = PAPER.support_displacement_m
    r = transient(PAPER, mu=0.25, duration_s=0.01, support_displacement_ramp=[(0.005, 1.2 * u)], name_branch=False)
    # the disc follows the static equilibrium, linear in u: 1.2 times at the end
    assert r.q[-1, 0] == pytest.approx(1.2 * r.y_d_eq_m, rel=0.05)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"duration_s": 0.0}, "duration_s"),
        ({"duration_s": -1.0}, "duration_s"),
        ({"duration_s": MAX_DURATION_S * 1.01}, "duration_s"),
        ({"duration_s": math.nan}, "duration_s"),
        ({"duration_s": 0.01, "perturbation_m": math.inf}, "perturbation_m"),
        ({"duration_s": 0.01, "output_rate_hz": 0.0}, "output_rate_hz"),
        ({"duration_s": 10.0, "output_rate_hz": 1e7}, "output_rate_hz"),
        ({"duration_s": 0.01, "mu_ramp": [(0.005, 0.3), (0.004, 0.31)]}, "mu"),
        ({"duration_s": 0.01, "mu_ramp": [(0.005, 0.3), (0.005, 0.31)]}, "mu"),
        ({"duration_s": 0.01, "mu_ramp": [(0.005, -0.1)]}, "mu[0].value"),
        ({"duration_s": 0.01, "mu_ramp": [(0.005, 5.0)]}, "mu[0].value"),
        ({"duration_s": 0.01, "mu_ramp": [(0.005, math.nan)]}, "mu[0].value"),
        ({"duration_s": 0.01, "mu_ramp": [(0.0, 0.31)]}, "mu"),
        ({"duration_s": 0.01, "support_displacement_ramp": [(math.inf, 1e-3)]}, "support_displacement_m[0].time"),
        ({"duration_s": 0.01, "perturbation_m": -1e-3}, "perturbation_m"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs: dict[str, object], name: str) -> None:
    with pytest.raises(InvalidParameterError) as info:
        transient(PAPER, mu=0.3, name_branch=False, **kwargs)  # type: ignore[arg-type]
    assert info.value.name == name


def test_bad_mu_is_a_clear_error() -> None:
    for mu in (-0.1, math.nan, 3.0):
        with pytest.raises(InvalidParameterError, match="mu"):
            transient(PAPER, mu=mu, duration_s=0.01, name_branch=False)


def test_no_contact_at_t0_is_a_clear_error() -> None:
    with pytest.raises(NoContactError):
        transient(PAPER.with_displacement(-1e-4), mu=0.3, duration_s=0.01, name_branch=False)
