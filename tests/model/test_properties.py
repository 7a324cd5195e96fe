"""Property-based tests (hypothesis) over parameters, fields and friction coefficients."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from squeal_model import ModelParams, NoContactError, analyse, make_params, sample_cell_modulus

from . import reference as ref
from .conftest import gradient_field


def _log_uniform(lo: float, hi: float) -> st.SearchStrategy[float]:
    return st.floats(math.log(lo), math.log(hi)).map(math.exp)


PARAMS = st.fixed_dictionaries(
    {
        "disc_mass_kg": _log_uniform(0.5, 20.0),
        "disc_stiffness_n_per_m": _log_uniform(1e8, 1e10),
        "pad_mass_kg": _log_uniform(0.01, 0.5),
        "pad_inertia_kg_m2": _log_uniform(1e-6, 1e-4),
        "support_stiffness_1_n_per_m": _log_uniform(1e4, 1e6),
        "support_stiffness_2_n_per_m": _log_uniform(1e4, 1e6),
        "support_spacing_m": _log_uniform(0.005, 0.04),
        "support_displacement_m": _log_uniform(1e-5, 2e-3),
        "pad_length_m": _log_uniform(0.01, 0.05),
        "pad_width_m": _log_uniform(0.005, 0.03),
        "pad_thickness_m": _log_uniform(0.003, 0.02),
        "young_modulus_pa": _log_uniform(1e8, 1e10),
        "nx": st.integers(2, 40),
        "nz": st.integers(2, 40),
        "friction_arm_m": st.floats(0.0, 0.03),
        "pad_offset_m": st.floats(-0.01, 0.01),
    }
).map(lambda d: make_params("paper", d))

FIELD_KIND = st.sampled_from(["homogeneous", "lognormal", "gradient", "patch", "holes"])


def _field(p: ModelParams, kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "homogeneous":
        return np.full((p.nz, p.nx), p.young_modulus_pa)
    if kind == "lognormal":
        return p.young_modulus_pa * rng.lognormal(0.0, 1.0, (p.nz, p.nx))
    if kind == "gradient":
        return gradient_field(p, float(rng.uniform(-8, 8)), rng)
    if kind == "patch":
        sigma = float(rng.uniform(0, p.young_modulus_pa / 3))
        patch = float(np.exp(rng.uniform(np.log(2e-4), np.log(0.06))))
        return sample_cell_modulus(p, sigma, patch, rng)
    E = p.young_modulus_pa * rng.uniform(0.5, 1.5, (p.nz, p.nx))
    E[rng.random((p.nz, p.nx)) < 0.3] = 0.0  # cells of zero modulus (voids)
    E[0, 0] = p.young_modulus_pa
    return E


def _scales(p: ModelParams) -> np.ndarray:
    load = (p.support_stiffness_1_n_per_m + p.support_stiffness_2_n_per_m) * p.support_displacement_m
    return np.array([load, load, load * p.pad_length_m])


#: Found by Hypothesis (shrunk): eigenvalues spanning 5.7 decades (101 Hz, 2.4 kHz, 7.4 kHz), where the
#: reference's QZ solution of the badly scaled pencil (K, M) puts the lowest frequency 7.8e-8 off the
#: exact value (the core is within 1e-14 of it).
WIDE_SPREAD = make_params(
    "paper",
    {
        "disc_mass_kg": 2.718281828459045,
        "disc_stiffness_n_per_m": 5910522063.023291,
        "pad_mass_kg": 0.01831563888873418,
        "pad_inertia_kg_m2": 6.14421235332821e-06,
        "support_stiffness_1_n_per_m": 22026.465794806718,
        "support_stiffness_2_n_per_m": 22026.465794806718,
        "support_spacing_m": 0.01831563888873418,
        "support_displacement_m": 0.0009118819655545162,
        "pad_length_m": 0.01831563888873418,
        "pad_width_m": 0.01831563888873418,
        "pad_thickness_m": 0.006737946999085467,
        "young_modulus_pa": 178482300.96318725,
        "nx": 2,
        "nz": 2,
        "friction_arm_m": 0.0234375,
        "pad_offset_m": 0.0,
    },
)


@given(p=PARAMS, kind=FIELD_KIND, seed=st.integers(0, 2**32 - 1), mu=st.floats(0.0, 1.0))
@example(p=WIDE_SPREAD, kind="homogeneous", seed=0, mu=0.5)
def test_equilibrium_is_exact_consistent_and_agrees_with_the_reference(
    p: ModelParams, kind: str, seed: int, mu: float
) -> None:
    E = _field(p, kind, seed)
    runs = ref.consistent_runs(p, E, mu)
    try:
        a = analyse(p, mu=mu, modulus_pa=E)
    except NoContactError:
        assert runs == [], "the core found no contact where the reference found one"
        return
    eq = a.equilibrium
    found = [r[0] for r in runs]
    assert (eq.active_start, eq.active_stop) in found
    # residual of the unilateral spring law, and exact consistency of the active set
    assert np.all(np.abs(ref.residual(p, E, mu, eq.q)) <= 1e-10 * _scales(p))
    delta = eq.q[0] - eq.q[1] - ref.cell_x(p) * eq.q[2]
    closed = np.zeros(p.nx, dtype=bool)
    closed[eq.active_start : eq.active_stop] = True
    np.testing.assert_array_equal(delta > 0, closed)
    assume(len(found) == 1)
    r = ref.analyse(p, E, mu)
    np.testing.assert_allclose(eq.q[:2], r.equilibrium.q[:2], rtol=1e-9)
    np.testing.assert_allclose(
        eq.q[2], r.equilibrium.q[2], rtol=1e-9, atol=1e-9 * abs(r.equilibrium.q[1]) / p.pad_length_m
    )
    np.testing.assert_allclose(eq.normal_force_n, r.equilibrium.normal_force, rtol=1e-9)
    # next to a coalescence the eigenvalues are too ill-conditioned for a first-order error bound
    lam = np.sort_complex(r.modes.eigenvalues)
    gap = min(abs(lam[i] - lam[j]) for i in range(3) for j in range(i + 1, 3))
    assume(gap > 1e-5 * abs(lam).max() or abs(lam.imag).max() > 1e-5 * abs(lam).max())
    ref.assert_modes_match(
        np.array([m.frequency_hz for m in a.modes]),
        np.array([m.growth_rate_per_s for m in a.modes]),
        r.modes,
        participation=np.array([list(m.participation.values()) for m in a.modes]),
        ptol=1e-9 * max(1.0, r.modes.condition),  # eigenvectors are as sensitive as their basis
        # both solvers' rounding, through each eigenvalue's condition number and the spread
        root_tolerance=ref.root_error_bound(p, eq.stiffness, r.equilibrium.stiffness),
    )


def _exact_eigenvalue(p: ModelParams, K: np.ndarray, near: float) -> float:
    """The real eigenvalue of the float matrix ``M^-1 K`` next to ``near``, by rational arithmetic.

    Bisection on the exact characteristic polynomial of the matrix as stored (entries and
    masses read as exact rationals), to well below float resolution.
    """
    m = [Fraction(p.disc_mass_kg), Fraction(p.pad_mass_kg), Fraction(p.pad_inertia_kg_m2)]
    A = [[Fraction(float(K[i, j])) / m[i] for j in range(3)] for i in range(3)]
    trace = A[0][0] + A[1][1] + A[2][2]
    minors = sum(A[i][i] * A[j][j] - A[i][j] * A[j][i] for i in range(3) for j in range(i + 1, 3))
    det = (
        A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1])
        - A[0][1] * (A[1][0] * A[2][2] - A[1][2] * A[2][0])
        + A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0])
    )

    def poly(x: Fraction) -> Fraction:
        return x**3 - trace * x**2 + minors * x - det

    lo, hi = Fraction(near) * Fraction(999, 1000), Fraction(near) * Fraction(1001, 1000)
    assert (poly(lo) > 0) != (poly(hi) > 0), "no eigenvalue within 0.1 % of the guess"
    for _ in range(70):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if (poly(mid) > 0) == (poly(lo) > 0) else (lo, mid)
    return float(lo)


def test_core_frequencies_are_exact_where_the_eigenvalues_spread_widely() -> None:
    # the tolerance above is the reference's: the core's lowest mode is right to round-off
    a = analyse(WIDE_SPREAD, mu=0.5)
    for m in a.modes:
        omega = 2 * math.pi * m.frequency_hz
        exact = _exact_eigenvalue(WIDE_SPREAD, a.equilibrium.stiffness, omega**2)
        assert abs(omega - math.sqrt(exact)) <= 1e-13 * omega


@given(p=PARAMS, kind=FIELD_KIND, seed=st.integers(0, 2**32 - 1))
def test_without_friction_the_system_is_symmetric_and_stable(p: ModelParams, kind: str, seed: int) -> None:
    E = _field(p, kind, seed)
    a = analyse(p, mu=0.0, modulus_pa=E)  # frictionless contact always exists for u > 0
    K = a.equilibrium.stiffness
    np.testing.assert_array_equal(K, K.T)
    assert not a.unstable
    for m in a.modes:
        assert abs(m.growth_rate_per_s) <= 1e-9 * 2 * math.pi * m.frequency_hz
        np.testing.assert_allclose(sum(m.participation.values()), 1.0, rtol=1e-12)


@given(p=PARAMS, seed=st.integers(0, 2**32 - 1), mu=st.floats(0.0, 1.0))
def test_modes_are_sorted_and_growth_comes_in_pairs(p: ModelParams, seed: int, mu: float) -> None:
    E = _field(p, "patch", seed)
    try:
        a = analyse(p, mu=mu, modulus_pa=E)
    except NoContactError:
        return
    f = np.array([m.frequency_hz for m in a.modes])
    g = np.array([m.growth_rate_per_s for m in a.modes])
    assert np.all(np.diff(f) >= 0)
    big = np.abs(g) > 1e-7 * np.hypot(2 * math.pi * f, g)
    if big.any() and np.all(f[big] > 0):
        # a lock-in pair: equal frequencies, opposite growth rates
        assert big.sum() == 2
        i, j = np.flatnonzero(big)
        np.testing.assert_allclose(f[i], f[j], rtol=1e-9)
        np.testing.assert_allclose(g[i], -g[j], rtol=1e-6)


def test_local_and_ci_runs_use_the_same_derandomised_profile() -> None:
    # tests/conftest.py loads it unconditionally; Hypothesis would otherwise pick "ci" under CI=true
    current = settings.default
    assert current.derandomize and current.database is None and current.max_examples == 60
