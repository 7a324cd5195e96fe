"""Complex eigenvalue analysis: analytic limits, lock-in, sorting, participation, convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest

from squeal_model import (
    DOF_NAMES,
    InvalidParameterError,
    StudyPoint,
    analyse,
    complex_modes_batch,
    homogeneous_field,
    make_params,
    mass_diagonal,
    run_study,
    sample_cell_modulus,
)

from . import reference as ref
from .conftest import FIELD_CASES


def _arrays(a):
    f = np.array([m.frequency_hz for m in a.modes])
    g = np.array([m.growth_rate_per_s for m in a.modes])
    return f, g


@pytest.mark.parametrize("case", [c for c in FIELD_CASES], ids=[c.name for c in FIELD_CASES])
def test_frictionless_problem_is_symmetric_with_real_eigenvalues(case) -> None:
    a = analyse(case.params, mu=0.0, modulus_pa=case.modulus_pa)
    K = a.equilibrium.stiffness
    np.testing.assert_array_equal(K, K.T)
    assert np.all(np.linalg.eigvalsh(K) > 0)  # positive definite: no divergence either
    M = np.diag(mass_diagonal(case.params))
    lam = np.linalg.eigvals(np.linalg.solve(M, K))
    assert np.all(np.abs(lam.imag) <= 1e-12 * np.abs(lam).max())
    f, g = _arrays(a)
    assert not a.unstable
    assert np.all(np.abs(g) <= 1e-9 * 2 * math.pi * f)
    assert np.all(f > 0)


def test_locked_pair_has_one_frequency_and_opposite_growth_rates(paper) -> None:
    a = analyse(paper, mu=0.3)
    f, g = _arrays(a)
    assert a.unstable
    locked = [i for i in range(2) if abs(f[i + 1] - f[i]) <= 1e-10 * f[i]]
    assert len(locked) == 1
    i = locked[0]
    assert g[i] < 0 < g[i + 1]  # sorted by growth rate within a frequency
    np.testing.assert_allclose(g[i], -g[i + 1], rtol=1e-9)
    assert [m.unstable for m in a.modes][i : i + 2] == [False, True]
    other = 2 if i == 0 else 0
    assert abs(g[other]) <= 1e-9 * 2 * math.pi * f[other] and not a.modes[other].unstable
    # participations of the two halves of the pair are the same
    np.testing.assert_allclose(
        list(a.modes[i].participation.values()), list(a.modes[i + 1].participation.values()), atol=1e-9
    )
    for m in a.modes:
        s = math.hypot(m.growth_rate_per_s, 2 * math.pi * m.frequency_hz)
        np.testing.assert_allclose(m.damping_ratio, -m.growth_rate_per_s / s, rtol=1e-12, atol=1e-15)


def test_growth_rates_vanish_or_come_in_locked_pairs_along_mu(paper) -> None:
    """Undamped model: every mode has a = 0 unless two modes share a frequency with +a, -a."""
    seen = set()
    for mu in np.linspace(0.0, 1.0, 21):
        a = analyse(paper, mu=float(mu))
        f, g = _arrays(a)
        tiny = np.abs(g) <= 1e-9 * 2 * math.pi * f
        seen.add(a.unstable)
        if not a.unstable:
            assert np.all(tiny)
            continue
        pair = np.flatnonzero(~tiny)
        assert pair.size == 2 and pair[1] == pair[0] + 1
        np.testing.assert_allclose(f[pair[0]], f[pair[1]], rtol=1e-10)
        np.testing.assert_allclose(g[pair[0]], -g[pair[1]], rtol=1e-9)
    assert seen == {True, False}


def test_modes_are_three_and_sorted_by_frequency_with_participations_summing_to_one() -> None:
    for case in FIELD_CASES:
        a = analyse(case.params, mu=case.mu, modulus_pa=case.modulus_pa)
        assert len(a.modes) == 3
        f, _ = _arrays(a)
        assert np.all(np.diff(f) >= 0)
        for m in a.modes:
            assert tuple(m.participation) == DOF_NAMES
            shares = np.array(list(m.participation.values()))
            assert np.all(shares >= 0) and np.all(shares <= 1)
            np.testing.assert_allclose(shares.sum(), 1.0, rtol=1e-12)


def test_uncoupled_stiffness_gives_textbook_modes(small) -> None:
    m = mass_diagonal(small)
    omega = 2 * math.pi * np.array([5000.0, 1000.0, 3000.0])
    K = np.diag(m * omega**2)
    modes = complex_modes_batch(small, K[None], vectors=True)
    np.testing.assert_allclose(modes.frequency_hz[0], [1000.0, 3000.0, 5000.0], rtol=1e-12)
    np.testing.assert_array_equal(modes.growth_rate_per_s[0], 0.0)
    assert modes.participation is not None
    np.testing.assert_allclose(modes.participation[0], np.eye(3)[[1, 2, 0]], atol=1e-15)


def test_divergence_is_a_zero_frequency_growing_mode(small) -> None:
    """A negative stiffness eigenvalue: s = +-a real; the mode is the growing root."""
    m = mass_diagonal(small)
    K = np.diag(m * np.array([-((2 * math.pi * 50.0) ** 2), (2 * math.pi * 800.0) ** 2, (2 * math.pi * 900.0) ** 2]))
    modes = complex_modes_batch(small, K[None])
    np.testing.assert_allclose(modes.frequency_hz[0], [0.0, 800.0, 900.0], atol=1e-9)
    np.testing.assert_allclose(modes.growth_rate_per_s[0, 0], 2 * math.pi * 50.0, rtol=1e-12)
    np.testing.assert_allclose(modes.damping_ratio[0, 0], -1.0, rtol=1e-12)
    assert modes.unstable[0].tolist() == [True, False, False]
    r = ref.modes(small, K)
    ref.assert_modes_match(modes.frequency_hz[0], modes.growth_rate_per_s[0], r)


def test_instability_tolerance_is_configurable(paper) -> None:
    a = analyse(paper, mu=0.3)
    ratio = max(-m.damping_ratio for m in a.modes)  # a / |s| of the growing mode
    assert ratio > 0
    assert analyse(paper, mu=0.3, tolerance=0.5 * ratio).unstable
    assert not analyse(paper, mu=0.3, tolerance=2.0 * ratio).unstable
    for bad in (-1e-6, math.nan, math.inf, "1e-6", True):
        with pytest.raises(InvalidParameterError, match="tolerance"):
            analyse(paper, mu=0.3, tolerance=bad)


@pytest.mark.parametrize("mu", [0.2, 0.3])
def test_zero_sigma_is_the_homogeneous_pad(paper, mu: float) -> None:
    E = sample_cell_modulus(paper, 0.0, 1.5e-3, np.random.default_rng(0))
    np.testing.assert_allclose(E, homogeneous_field(paper), rtol=1e-13)
    homogeneous = analyse(paper, mu=mu)
    f_h, g_h = _arrays(homogeneous)
    result = run_study(paper, StudyPoint(mu=mu, sigma_pa=0.0, patch_m=1.5e-3, n_samples=20, seed=1))
    assert result.unstable == (20 if homogeneous.unstable else 0)
    np.testing.assert_allclose(result.frequency_hz, np.broadcast_to(f_h, (20, 3)), rtol=1e-12)
    np.testing.assert_allclose(result.growth_rate_per_s, np.broadcast_to(g_h, (20, 3)), rtol=1e-9, atol=1e-9)


def _smooth_field(p) -> np.ndarray:
    xs = (np.arange(p.nx) + 0.5) / p.nx
    zs = (np.arange(p.nz) + 0.5) / p.nz
    shape = 1 + 0.3 * np.sin(2 * np.pi * xs)[None, :] * np.cos(np.pi * zs)[:, None] + 0.2 * xs[None, :]
    return p.young_modulus_pa * shape


def _frequencies(nx: int, mu: float) -> np.ndarray:
    p = make_params("paper", {"nx": nx, "nz": max(2, 2 * nx // 3)})
    return _arrays(analyse(p, mu=mu, modulus_pa=_smooth_field(p)))[0]


def test_frequencies_converge_at_second_order_under_full_contact() -> None:
    """The column sums are midpoint rules: halving dx quarters the error."""
    f = [_frequencies(nx, 0.2) for nx in (25, 50, 100, 200, 400)]
    steps = [np.abs(f[i + 1] - f[i]).max() for i in range(len(f) - 1)]
    ratios = [steps[i] / steps[i + 1] for i in range(len(steps) - 1)]
    assert all(3.5 < r < 4.5 for r in ratios), ratios
    assert steps[-1] < 1e-5 * f[-1].max()


def test_frequencies_converge_under_partial_contact() -> None:
    f = [_frequencies(nx, 0.3) for nx in (50, 100, 200, 400, 800)]
    steps = [np.abs(f[i + 1] - f[i]).max() for i in range(len(f) - 1)]
    assert steps[-1] < steps[0] / 4
    assert steps[-1] < 1e-3 * f[-1].max()
