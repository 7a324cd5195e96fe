"""Static equilibrium: residuals, consistency of the active set, edges of contact, lift-off."""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import (
    EquilibriumError,
    NoContactError,
    SingularSystemError,
    analyse,
    column_stiffness,
    homogeneous_field,
    load_vector,
    solve_equilibrium_batch,
)

from . import reference as ref
from .conftest import FieldCase, gradient_field


def force_scales(p) -> np.ndarray:
    """Disc force, pad force (N) and pad moment (N m) scales of the residual."""
    load = (p.support_stiffness_1_n_per_m + p.support_stiffness_2_n_per_m) * p.support_displacement_m
    return np.array([load, load, load * p.pad_length_m])


def test_spring_balances_vanish_at_the_core_equilibrium(field_case: FieldCase) -> None:
    p, E, mu = field_case.params, field_case.modulus_pa, field_case.mu
    eq = analyse(p, mu=mu, modulus_pa=E).equilibrium
    r = ref.residual(p, E, mu, eq.q)
    assert np.all(np.abs(r) <= 1e-11 * force_scales(p)), r
    # the linear system with the active set's K holds too
    lin = eq.stiffness @ eq.q - load_vector(p)
    assert np.all(np.abs(lin) <= 1e-11 * force_scales(p)), lin


def test_active_set_is_exactly_where_springs_are_compressed(field_case: FieldCase) -> None:
    p = field_case.params
    eq = analyse(p, mu=field_case.mu, modulus_pa=field_case.modulus_pa).equilibrium
    x = ref.cell_x(p)
    delta = eq.q[0] - eq.q[1] - x * eq.q[2]
    np.testing.assert_allclose(eq.compression_m, delta, rtol=1e-12, atol=1e-15)
    closed = np.zeros(p.nx, dtype=bool)
    closed[eq.active_start : eq.active_stop] = True
    np.testing.assert_array_equal(delta > 0, closed)
    assert eq.active_stop > eq.active_start
    assert eq.active_start == 0 or eq.active_stop == p.nx  # a run from an edge (or all)
    # pressure is E delta / t on contact and zero off it; forces add up to the normal force
    np.testing.assert_array_equal(eq.pressure_pa[:, ~closed], 0.0)
    assert np.all(eq.pressure_pa[:, closed] >= 0)
    dx, dz = p.pad_length_m / p.nx, p.pad_width_m / p.nz
    np.testing.assert_allclose(eq.pressure_pa.sum() * dx * dz, eq.normal_force_n, rtol=1e-12)
    np.testing.assert_allclose(eq.contact_length_m, closed.sum() * dx, rtol=1e-12)


def test_contact_from_the_trailing_edge_for_a_stiff_leading_edge(small) -> None:
    E = gradient_field(small, -8.0)
    eq = analyse(small, mu=0.0, modulus_pa=E).equilibrium
    assert eq.active_start > 0 and eq.active_stop == small.nx
    assert eq.q[2] < 0  # the trailing end is tilted towards the disc
    # friction tilts the pad back (leading edge down): the open part shrinks
    starts = [analyse(small, mu=mu, modulus_pa=E).equilibrium.active_start for mu in (0.0, 0.1, 0.2, 0.3)]
    assert starts == sorted(starts, reverse=True) and starts[-1] < starts[0]


def test_contact_from_the_trailing_edge_for_a_stiff_trailing_support(small) -> None:
    p = small.replace(support_stiffness_1_n_per_m=0.0, support_stiffness_2_n_per_m=512e3)
    eq = analyse(p, mu=0.0).equilibrium
    assert eq.active_start > 0 and eq.active_stop == p.nx
    r = ref.equilibrium(p, homogeneous_field(p), 0.0)
    assert (r.start, r.stop) == (eq.active_start, eq.active_stop)


def test_homogeneous_contact_shortens_from_the_trailing_edge_as_mu_grows(small) -> None:
    eqs = [analyse(small, mu=mu).equilibrium for mu in (0.0, 0.2, 0.3, 0.4, 0.6, 0.8)]
    assert all(e.active_start == 0 for e in eqs)
    stops = [e.active_stop for e in eqs]
    assert stops[0] == small.nx and stops == sorted(stops, reverse=True) and stops[-1] < stops[1]
    # the leading edge carries the highest pressure once friction acts
    for e in eqs[1:]:
        assert np.argmax(e.pressure_pa[0]) == 0


def test_homogeneous_frictionless_equilibrium_in_closed_form(paper) -> None:
    """mu = 0, symmetric supports about the pad centre: no tilt, springs in series."""
    eq = analyse(paper, mu=0.0).equilibrium
    s0 = paper.young_modulus_pa * paper.pad_length_m * paper.pad_width_m / paper.pad_thickness_m
    kd = paper.disc_stiffness_n_per_m
    ks = paper.support_stiffness_1_n_per_m + paper.support_stiffness_2_n_per_m
    ke = s0 * kd / (s0 + kd)
    normal = ke * ks * paper.support_displacement_m / (ks + ke)
    np.testing.assert_allclose(eq.normal_force_n, normal, rtol=1e-12)
    np.testing.assert_allclose(eq.q[1], -ks * paper.support_displacement_m / (ks + ke), rtol=1e-12)
    np.testing.assert_allclose(eq.q[0], -normal / kd, rtol=1e-12)
    assert abs(eq.q[2]) * paper.pad_length_m < 1e-12 * abs(eq.q[1])
    np.testing.assert_allclose(eq.pressure_pa, normal / (paper.pad_length_m * paper.pad_width_m), rtol=1e-10)


def test_full_contact_stiffness_sums_in_closed_form(paper) -> None:
    """Midpoint sums of a homogeneous pad: S1 = S0 c, S2 = S0 (c^2 + L^2 (nx^2 - 1) / (12 nx^2))."""
    K = analyse(paper, mu=0.0).equilibrium.stiffness
    L, c, nx = paper.pad_length_m, paper.pad_offset_m, paper.nx
    s0 = paper.young_modulus_pa * L * paper.pad_width_m / paper.pad_thickness_m
    s1 = s0 * c
    s2 = s0 * (c * c + L * L * (nx * nx - 1) / (12 * nx * nx))
    k1, k2 = paper.support_stiffness_1_n_per_m, paper.support_stiffness_2_n_per_m
    x1, x2 = paper.support_spacing_m / 2 - c, paper.support_spacing_m / 2 + c
    expected = np.array(
        [
            [paper.disc_stiffness_n_per_m + s0, -s0, -s1],
            [-s0, k1 + k2 + s0, k2 * x2 - k1 * x1 + s1],
            [-s1, k2 * x2 - k1 * x1 + s1, k1 * x1**2 + k2 * x2**2 + s2],
        ]
    )
    np.testing.assert_allclose(K, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_friction_terms_of_the_stiffness_matrix(small) -> None:
    """Only the moment row depends on mu, linearly, through mu h (S0, S1)."""
    K0 = analyse(small, mu=0.0).equilibrium.stiffness
    eq = analyse(small, mu=0.1).equilibrium  # still full contact
    assert (eq.active_start, eq.active_stop) == (0, small.nx)
    dK = eq.stiffness - K0
    np.testing.assert_array_equal(dK[:2], 0.0)
    s0 = -K0[0, 1]
    s1 = -K0[0, 2]
    muh = 0.1 * small.friction_arm_m
    np.testing.assert_allclose(dK[2], [-muh * s0, muh * s0, muh * s1], rtol=1e-10)


@pytest.mark.parametrize("u", [0.0, -1e-4, -0.5e-3])
def test_no_contact_error_when_the_supports_do_not_push(small, u: float) -> None:
    p = small.with_displacement(u)
    with pytest.raises(NoContactError, match="lifts off") as info:
        analyse(p, mu=0.3)
    assert isinstance(info.value, EquilibriumError) and isinstance(info.value, ArithmeticError)
    assert "support_displacement_m" in str(info.value)
    with pytest.raises(NoContactError):
        solve_equilibrium_batch(p, column_stiffness(p, homogeneous_field(p))[None], 0.0)
    with pytest.raises(ref.RefNoContact):
        ref.equilibrium(p, homogeneous_field(p), 0.3)


def test_no_contact_error_names_the_failing_sample(small) -> None:
    k = np.repeat(column_stiffness(small, homogeneous_field(small))[None], 3, axis=0)
    good = solve_equilibrium_batch(small, k, 0.3)
    assert good.q.shape == (3, 3)
    with pytest.raises(NoContactError, match="sample 0"):
        solve_equilibrium_batch(small.with_displacement(-1e-3), k, 0.3)


def test_singular_system_error_is_an_equilibrium_error() -> None:
    assert issubclass(SingularSystemError, EquilibriumError)
    assert issubclass(NoContactError, EquilibriumError)


def test_batch_needs_one_column_per_spring_column(small) -> None:
    with pytest.raises(ValueError, match="columns"):
        solve_equilibrium_batch(small, np.ones((2, small.nx + 1)) * 1e7, 0.3)


@pytest.mark.parametrize("nx", [1, 15, 16, 17, 300])
def test_run_sums_match_direct_sums_and_do_not_depend_on_the_batch(nx: int) -> None:
    """The block prefix sums of the statics give every run's sums to round-off, the same bits in any batch."""
    from squeal_model.contact import _RunSums

    rng = np.random.default_rng(5)
    k = rng.uniform(0.0, 2e6, (40, nx))
    x = np.linspace(-0.015, 0.015, nx)
    start = rng.integers(0, nx + 1, 40)
    stop = rng.integers(0, nx + 1, 40)
    sums = _RunSums(k, x)
    S = sums.between(np.arange(40), start, stop)
    for i in range(40):
        j = np.arange(start[i], stop[i])
        expected = [k[i, j].sum(), (k[i, j] * x[j]).sum(), (k[i, j] * x[j] ** 2).sum()]
        scale = [k[i].sum(), (k[i] * abs(x)).sum(), (k[i] * x**2).sum()]
        assert np.all(np.abs(S[i] - expected) <= 1e-13 * np.asarray(scale)), (i, S[i], expected)
    part = _RunSums(k[10:25], x).between(np.arange(15), start[10:25], stop[10:25])
    np.testing.assert_array_equal(part, S[10:25])
