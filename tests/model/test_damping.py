"""Viscous damping (spec section 10): limits, a direct solve, decay rates and the destabilisation paradox."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly

from squeal_model import (
    InvalidParameterError,
    ModelParams,
    StudyPoint,
    analyse,
    column_stiffness,
    complex_modes_batch,
    homogeneous_field,
    make_params,
    mass_diagonal,
    mu_grid,
    run_study,
    solve_equilibrium_batch,
    sweep,
)
from squeal_model.modes import damping_diagonal, state_matrices

from .conftest import FIELD_CASES

RATIOS = ("disc_damping_ratio", "pad_damping_ratio", "tilt_damping_ratio")


def _damped(params: ModelParams, zd: float, zp: float, zt: float) -> ModelParams:
    return params.replace(disc_damping_ratio=zd, pad_damping_ratio=zp, tilt_damping_ratio=zt)


def _roots(modes, i: int = 0) -> np.ndarray:
    return modes.growth_rate_per_s[i] + 2j * math.pi * modes.frequency_hz[i]


@pytest.mark.parametrize("name", RATIOS)
@pytest.mark.parametrize("value", [-0.01, 1.0, 1.5, math.nan, math.inf])
def test_damping_ratios_outside_zero_one_are_rejected(name: str, value: float) -> None:
    with pytest.raises(InvalidParameterError, match=name) as info:
        make_params("paper", {name: value})
    assert info.value.name == name


def test_damping_defaults_to_zero_and_the_presets_are_undamped() -> None:
    for preset in ("paper", "paper-as-printed"):
        p = make_params(preset)
        assert [getattr(p, n) for n in RATIOS] == [0.0, 0.0, 0.0]
        assert not p.damped
        np.testing.assert_array_equal(damping_diagonal(p), np.zeros(3))
    assert make_params("paper", {"tilt_damping_ratio": 0.5}).damped


def test_damping_coefficients_follow_section_10(paper: ModelParams) -> None:
    p = _damped(paper, 0.01, 0.02, 0.03)
    k1, k2 = p.support_stiffness_1_n_per_m, p.support_stiffness_2_n_per_m
    x1, x2 = p.support_arms_m
    kh = p.young_modulus_pa * (p.pad_length_m / p.nx) * p.pad_width_m / p.pad_thickness_m
    xs = [p.pad_offset_m - p.pad_length_m / 2 + (j + 0.5) * p.pad_length_m / p.nx for j in range(p.nx)]
    s0h, s2h = kh * p.nx, kh * sum(x * x for x in xs)
    expected = [
        2 * 0.01 * math.sqrt(p.disc_stiffness_n_per_m * p.disc_mass_kg),
        2 * 0.02 * math.sqrt((k1 + k2 + s0h) * p.pad_mass_kg),
        2 * 0.03 * math.sqrt((k1 * x1**2 + k2 * x2**2 + s2h) * p.pad_inertia_kg_m2),
    ]
    np.testing.assert_allclose(damping_diagonal(p), expected, rtol=1e-13)


@pytest.mark.parametrize("case", FIELD_CASES[::3], ids=[c.name for c in FIELD_CASES[::3]])
def test_state_space_without_damping_is_section_4(case) -> None:
    """The 6 x 6 state-space roots with C = 0 are the section-4 modes to round-off, and the
    section-4 path itself is what runs when every ratio is zero (bit for bit)."""
    p = case.params
    eq = solve_equilibrium_batch(p, column_stiffness(p, case.modulus_pa)[None], case.mu)
    undamped = complex_modes_batch(p, eq.stiffness, vectors=True)
    s6 = np.linalg.eigvals(state_matrices(p, eq.stiffness))[0]
    s = _roots(undamped)
    scale = np.abs(s).max()
    for root in s:
        assert np.abs(s6 - root).min() <= 1e-12 * scale
    for root in np.conj(s):
        assert np.abs(s6 - root).min() <= 1e-12 * scale
    # A vanishing damping ratio takes the state-space path and meets section 4 continuously.
    # (The two halves of a locked pair share one frequency only without damping, so the
    # modes are compared as a set: each section-4 mode has its damped twin.)
    tiny = complex_modes_batch(_damped(p, 1e-13, 1e-13, 1e-13), eq.stiffness, vectors=True)
    assert tiny.participation is not None and undamped.participation is not None
    s_tiny = _roots(tiny)
    for k, root in enumerate(s):
        twin = int(np.argmin(np.abs(s_tiny - root)))
        assert abs(s_tiny[twin] - root) <= 1e-8 * scale
        assert tiny.unstable[0, twin] == undamped.unstable[0, k]
        np.testing.assert_allclose(tiny.participation[0, twin], undamped.participation[0, k], atol=1e-6)


def _det_polynomial(M: np.ndarray, C: np.ndarray, K: np.ndarray, scale: float) -> np.ndarray:
    """Coefficients (ascending) of ``det(sigma^2 M w^2 + sigma C w + K)`` in ``sigma = s / w``."""
    entry = [[np.array([K[i, j], C[i, j] * scale, M[i, j] * scale**2]) for j in range(3)] for i in range(3)]

    def minor(r: tuple[int, int], c: tuple[int, int]) -> np.ndarray:
        plus = npoly.polymul(entry[r[0]][c[0]], entry[r[1]][c[1]])
        return npoly.polysub(plus, npoly.polymul(entry[r[0]][c[1]], entry[r[1]][c[0]]))

    det = npoly.polymul(entry[0][0], minor((1, 2), (1, 2)))
    det = npoly.polysub(det, npoly.polymul(entry[0][1], minor((1, 2), (0, 2))))
    return npoly.polyadd(det, npoly.polymul(entry[0][2], minor((1, 2), (0, 1))))


@pytest.mark.parametrize("mu", [0.0, 0.2, 0.29, 0.5])
@pytest.mark.parametrize("ratios", [(0.01, 0.0, 0.0), (0.01, 0.01, 0.01), (0.05, 0.2, 0.1), (0.0, 0.0, 0.3)])
def test_damped_modes_solve_the_characteristic_polynomial(paper: ModelParams, mu: float, ratios) -> None:
    """The kept roots are roots of ``det(s^2 M + s C + K) = 0``, expanded as a 6th-degree polynomial."""
    p = _damped(paper.with_grid(30, 20), *ratios)
    a = analyse(p, mu=mu)
    M, C, K = np.diag(mass_diagonal(p)), np.diag(damping_diagonal(p)), a.equilibrium.stiffness
    w = 2 * math.pi * 4000.0
    sigma = npoly.polyroots(_det_polynomial(M, C, K, w)) * w
    assert sigma.size == 6
    for mode in a.modes:
        s = mode.growth_rate_per_s + 2j * math.pi * mode.frequency_hz
        assert mode.frequency_hz >= 0
        assert np.abs(sigma - s).min() <= 1e-7 * abs(s)
    # the kept roots with their conjugates are all six roots
    kept = np.array([m.growth_rate_per_s + 2j * math.pi * m.frequency_hz for m in a.modes])
    everything = np.concatenate([kept, np.conj(kept)])
    for root in sigma:
        assert np.abs(everything - root).min() <= 1e-7 * abs(root)


@pytest.mark.parametrize("zeta", [0.001, 0.005, 0.02])
def test_small_equal_damping_decays_modes_at_zeta_omega(paper: ModelParams, zeta: float) -> None:
    """Without friction every mode decays; to first order at ``-v^T C v / (2 v^T M v)``, of order ``zeta omega``."""
    p = paper.with_grid(30, 20)
    undamped = analyse(p, mu=0.0)
    damped = analyse(_damped(p, zeta, zeta, zeta), mu=0.0)
    M, C = np.diag(mass_diagonal(p)), np.diag(damping_diagonal(_damped(p, zeta, zeta, zeta)))
    lam, v = np.linalg.eig(np.linalg.solve(M, undamped.equilibrium.stiffness))
    order = np.argsort(lam.real)
    for k, mode in enumerate(damped.modes):
        vk = v[:, order[k]].real
        first_order = -(vk @ C @ vk) / (2 * vk @ M @ vk)
        omega = 2 * math.pi * undamped.modes[k].frequency_hz
        assert not mode.unstable
        assert mode.growth_rate_per_s < 0
        np.testing.assert_allclose(mode.growth_rate_per_s, first_order, rtol=5 * zeta)
        assert 0.1 * zeta * omega < -mode.growth_rate_per_s < 10 * zeta * omega
        modulus = math.hypot(mode.growth_rate_per_s, 2 * math.pi * mode.frequency_hz)
        np.testing.assert_allclose(mode.damping_ratio, -mode.growth_rate_per_s / modulus)
        np.testing.assert_allclose(sum(mode.participation.values()), 1.0)


def _homogeneous_sweep(params: ModelParams, mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = np.broadcast_to(column_stiffness(params, homogeneous_field(params)), (mus.size, params.nx))
    modes = complex_modes_batch(params, solve_equilibrium_batch(params, k, mus).stiffness)
    return modes.system_unstable, modes.growth_rate_per_s.max(axis=1)


def test_destabilisation_paradox(paper: ModelParams) -> None:
    """Section 10 on the paper preset, homogeneous pad: damping one DOF lowers the onset far below the
    undamped window with slow growth; equal 1 % narrows the window; 2 % on all three removes it."""
    mus = mu_grid(0.0, 1.0, 0.005)
    unstable, _ = _homogeneous_sweep(paper, mus)
    window = mus[unstable]
    assert window.size and window.min() > 0.25 and window.max() < 0.35
    # one-DOF damping: unstable from about 0.18, slowly at mu = 0.2 (a few 1/s against hundreds)
    for ratios in ((0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.01)):
        one, growth = _homogeneous_sweep(_damped(paper, *ratios), mus)
        assert mus[one].min() < 0.2 < window.min() - 0.05
        g02 = growth[np.flatnonzero(np.isclose(mus, 0.2))[0]]
        assert 0.5 < g02 < 20.0
        assert mus[one].max() > window.max()  # and the window widens at its upper end too
    # equal damping: a narrower window inside the undamped one
    equal, _ = _homogeneous_sweep(_damped(paper, 0.01, 0.01, 0.01), mus)
    assert equal.any()
    assert window.min() <= mus[equal].min() and mus[equal].max() <= window.max()
    assert equal.sum() < unstable.sum()
    # 2 % on all three DOFs: stable everywhere
    removed, growth = _homogeneous_sweep(_damped(paper, 0.02, 0.02, 0.02), mus)
    assert not removed.any() and growth.max() < 0


def test_damped_study_does_not_depend_on_batching(paper: ModelParams) -> None:
    p = _damped(paper.with_grid(60, 40), 0.01, 0.0, 0.0)
    point = StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=2e-3, n_samples=40, seed=3)
    a = run_study(p, point, batch_size=40)
    b = run_study(p, point, batch_size=7)
    np.testing.assert_array_equal(a.frequency_hz, b.frequency_hz)
    np.testing.assert_array_equal(a.growth_rate_per_s, b.growth_rate_per_s)
    # damping changes the study: the disc damping's slow growth makes more samples unstable
    undamped = run_study(paper.with_grid(60, 40), point)
    assert not np.array_equal(a.growth_rate_per_s, undamped.growth_rate_per_s)


def test_sweeps_see_the_damping(paper: ModelParams) -> None:
    """A friction sweep of a damped pad locates the damped window (bisected edges), not the undamped one."""
    p = paper.with_grid(60, 10)
    plain = sweep(p, mu_grid(0.1, 0.5, 0.01)).lock_in
    damped = sweep(_damped(p, 0.01, 0.0, 0.0), mu_grid(0.1, 0.5, 0.01)).lock_in
    assert len(plain) == 1 and len(damped) >= 1
    assert damped[0].mu_start < plain[0].mu_start - 0.05
    assert analyse(_damped(p, 0.01, 0.0, 0.0), mu=damped[0].mu_start).unstable
    assert not analyse(_damped(p, 0.01, 0.0, 0.0), mu=damped[0].mu_start - 2e-4).unstable
