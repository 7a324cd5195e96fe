"""The C physics of the native FMU against the Python core (spec sections 2-4), to 1e-9 relative.

The C code is compiled with its test entry points and called through ctypes, so every
quantity of an analysis (equilibrium, active run, modes, participation, stiffness matrix)
and the transition matrix of the time response are compared with ``squeal_model`` directly.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from scipy.linalg import expm

from fmu.native.build import compile_test_library, linux_compiler
from squeal_model import (
    DOF_NAMES,
    EquilibriumError,
    InvalidParameterError,
    analyse,
    make_params,
    mass_diagonal,
    state_matrices,
)
from squeal_model.modes import damping_diagonal

from .native_support import Case, NativeError, NativePhysics, missing, random_cases

pytestmark = [
    pytest.mark.fmu,
    pytest.mark.skipif(
        missing(linux_compiler() is None), reason="no C compiler (gcc/cc) to build the native FMU physics"
    ),
]

RTOL = 1e-9
PAPER = make_params("paper")
CASES = random_cases(90, seed=20261215)


@pytest.fixture(scope="module")
def native(tmp_path_factory: pytest.TempPathFactory) -> Iterator[NativePhysics]:
    yield NativePhysics(compile_test_library(tmp_path_factory.mktemp("native") / "squeal_native_test.so"))


def assert_close(actual: float | np.ndarray, expected: float | np.ndarray, what: str, scale: float = 0.0) -> None:
    """``|actual - expected| <= 1e-9 max(|expected|, scale)`` elementwise (scale for round-off zeros)."""
    a, e = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    bound = RTOL * np.maximum(np.abs(e), scale)
    assert np.all(np.abs(a - e) <= bound), f"{what}: C {a!r} != core {e!r} (bound {bound!r})"


def compare(native: NativePhysics, params, mu: float, field: np.ndarray | None) -> None:  # type: ignore[no-untyped-def]
    ref = analyse(params, mu=mu, modulus_pa=field)
    got = native.analyse(params, mu, field)
    eq = ref.equilibrium
    assert (got.start, got.stop) == (eq.active_start, eq.active_stop)
    assert_close(got.q[:2], eq.q[:2], "q")
    # the tilt is a round-off zero on a balanced pad: judged on the tilt scale |y_p| / L, not on itself
    assert_close(got.q[2], eq.q[2], "phi", scale=float(np.abs(eq.q[:2]).max()) / params.pad_length_m)
    assert_close(got.stiffness, eq.stiffness, "K", scale=float(np.abs(eq.stiffness).max()))
    assert_close(got.normal_force_n, eq.normal_force_n, "normal force")
    assert_close(got.contact_length_m, eq.contact_length_m, "contact length")
    assert_close(got.max_pressure_pa, eq.max_pressure_pa, "max pressure")
    for k, mode in enumerate(ref.modes):
        assert_close(got.frequency_hz[k], mode.frequency_hz, f"mode {k + 1} frequency")
        # an eigenvalue is known to 1e-9 of its modulus |s|, not of its (much smaller) real part
        modulus = float(np.hypot(mode.growth_rate_per_s, 2 * np.pi * mode.frequency_hz))
        assert_close(got.growth_rate_per_s[k], mode.growth_rate_per_s, f"mode {k + 1} growth rate", scale=modulus)
        assert_close(got.damping_ratio[k], mode.damping_ratio, f"mode {k + 1} damping ratio", scale=1.0)
        assert bool(got.unstable[k]) == mode.unstable, f"mode {k + 1} unstable flag"
        expected_share = [mode.participation[name] for name in DOF_NAMES]
        assert_close(got.participation[k], expected_share, f"mode {k + 1} participation", scale=1.0)


@pytest.mark.parametrize("mu", [0.0, 0.1, 0.2, 0.25, 0.3, 0.35, 0.6, 1.0])
def test_homogeneous_paper_pad_matches_core(native: NativePhysics, mu: float) -> None:
    compare(native, PAPER, mu, None)


def test_paper_lock_in_is_reproduced(native: NativePhysics) -> None:
    got = native.analyse(PAPER, 0.3)
    assert got.unstable.any()
    assert got.growth_rate_per_s.max() > 100.0
    ref = analyse(PAPER, mu=0.3)
    assert sum(m.unstable for m in ref.modes) == int(got.unstable.sum())


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"case{c.index}")
def test_random_cases_match_core(native: NativePhysics, case: Case) -> None:
    try:
        analyse(case.params, mu=case.mu, modulus_pa=case.field)
    except EquilibriumError as exc:
        with pytest.raises(NativeError) as info:
            native.analyse(case.params, case.mu, case.field)
        assert info.value.code in (3, 4)
        assert ("lifts off" in str(exc)) == ("lifts off" in info.value.message)
        return
    compare(native, case.params, case.mu, case.field)


def test_random_cases_cover_partial_contact_lock_in_and_lift_off() -> None:
    """The seeded set holds at least 50 analysable cases, with partial contact, lock-in and lift-off."""
    partial = locked = lift_off = ok = 0
    for case in CASES:
        try:
            a = analyse(case.params, mu=case.mu, modulus_pa=case.field)
        except EquilibriumError:
            lift_off += 1
            continue
        ok += 1
        partial += a.equilibrium.active_stop - a.equilibrium.active_start < case.params.nx
        locked += any(m.unstable for m in a.modes)
    assert ok >= 50
    assert partial >= 10
    assert locked >= 5
    assert lift_off >= 3


@pytest.mark.parametrize("mu", [0.1, 0.2, 0.3, 0.6])
@pytest.mark.parametrize(
    "ratios", [(0.01, 0.01, 0.01), (0.02, 0.02, 0.02), (0.01, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.03)]
)
def test_damped_modes_match_core(native: NativePhysics, mu: float, ratios: tuple[float, float, float]) -> None:
    """Spec section 10: the 6 x 6 state-space roots, the upper root of each pair, as the core."""
    params = PAPER.replace(disc_damping_ratio=ratios[0], pad_damping_ratio=ratios[1], tilt_damping_ratio=ratios[2])
    assert_close(native.damping(params), damping_diagonal(params), "damping diagonal")
    compare(native, params, mu, None)


@pytest.mark.parametrize(
    "geometry",
    [
        {"chamfer_leading_m": 3e-3},
        {"chamfer_trailing_m": 5e-3},
        {"slot_width_m": 2e-3},
        {"slot_width_m": 4e-3, "slot_position_m": -6e-3, "chamfer_leading_m": 1e-3, "chamfer_trailing_m": 2e-3},
    ],
)
@pytest.mark.parametrize("mu", [0.2, 0.3, 0.8])
def test_chamfers_and_slots_match_core(native: NativePhysics, mu: float, geometry: dict[str, float]) -> None:
    """Spec section 12: removed columns carry no spring and no pressure and do not count as contact."""
    compare(native, make_params("paper", {"nx": 120, "nz": 10, **geometry}), mu, None)


def test_partial_contact_from_the_leading_edge_at_high_friction(native: NativePhysics) -> None:
    got = native.analyse(PAPER, 1.0)
    ref = analyse(PAPER, mu=1.0)
    assert got.start == 0 and got.stop == ref.equilibrium.active_stop < PAPER.nx


def test_lift_off_is_an_error_naming_the_cause(native: NativePhysics) -> None:
    with pytest.raises(NativeError, match="lifts off the disc completely") as info:
        native.analyse(PAPER.with_displacement(-1e-4), 0.3)
    assert info.value.code == 3


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("disc_mass_kg", -1.0),
        ("disc_mass_kg", float("nan")),
        ("pad_inertia_kg_m2", 0.0),
        ("friction_arm_m", -0.01),
        ("support_stiffness_1_n_per_m", float("inf")),
        ("pad_offset_m", float("nan")),
        ("nx", 1),
        ("nz", 100_001),
        ("slot_width_m", -1e-3),
        ("chamfer_trailing_m", float("nan")),
        ("disc_damping_ratio", 1.0),
        ("tilt_damping_ratio", -0.1),
        ("chamfer_leading_m", 0.03),
    ],
)
def test_bad_parameters_are_rejected_with_the_cores_words(native: NativePhysics, name: str, value: float) -> None:
    """The C checks give exactly the message of ``squeal_model`` (ModelParams validation)."""
    with pytest.raises(InvalidParameterError) as core:
        make_params("paper", {name: value})
    values = PAPER.to_dict()
    values[name] = value
    params = object.__new__(type(PAPER))
    for key, v in values.items():
        object.__setattr__(params, key, v)
    with pytest.raises(NativeError) as info:
        native.analyse(params, 0.3)
    assert info.value.message == str(core.value)


def test_bad_friction_is_rejected(native: NativePhysics) -> None:
    with pytest.raises(NativeError, match="mu: friction coefficient must be finite and >= 0"):
        native.analyse(PAPER, -0.1)


def test_bad_fields_are_rejected(native: NativePhysics) -> None:
    p = make_params("paper", {"nx": 4, "nz": 3})
    field = np.full((3, 4), 3e9)
    field[1, 2] = -1.0
    with pytest.raises(NativeError, match=r"row 1, column 2 .* must not be negative"):
        native.analyse(p, 0.3, field)
    field[1, 2] = np.inf
    with pytest.raises(NativeError, match="must be finite"):
        native.analyse(p, 0.3, field)
    with pytest.raises(NativeError, match="zero everywhere"):
        native.analyse(p, 0.3, np.zeros((3, 4)))


DAMPED = PAPER.replace(disc_damping_ratio=0.01, pad_damping_ratio=0.02, tilt_damping_ratio=0.005)


@pytest.mark.parametrize("damped", [False, True], ids=["undamped", "damped"])
@pytest.mark.parametrize("mu", [0.2, 0.3, 0.8])
@pytest.mark.parametrize("dt", [1e-7, 1e-5, 1e-4, 2e-3])
def test_transition_matrix_matches_scipy_expm(native: NativePhysics, mu: float, dt: float, damped: bool) -> None:
    """exp(A dt) of the adapter's time response (scaling and squaring Pade 13 in C)."""
    params = DAMPED if damped else PAPER
    K = analyse(params, mu=mu).equilibrium.stiffness
    expected = expm(state_matrices(params, K[None])[0] * dt)
    got = native.transition(K, mass_diagonal(params), damping_diagonal(params), dt)
    # entries of the four blocks differ by powers of omega: compare each block on its own scale
    for rows in (slice(0, 3), slice(3, 6)):
        for cols in (slice(0, 3), slice(3, 6)):
            block = expected[rows, cols]
            assert_close(got[rows, cols], block, f"block {rows}, {cols}", scale=float(np.abs(block).max()))
