"""Sensitivity of the lock-in pair to the column moduli (spec section 13): exact vs finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from squeal_model import (
    InvalidParameterError,
    ModelParams,
    NoContactError,
    make_params,
    mu_grid,
    sample_cell_modulus,
    sweep,
)
from squeal_model.sensitivity import coalescing_pair, sensitivity

from .test_properties import PARAMS, _field


def _finite_differences(
    params: ModelParams, mu: float, E: np.ndarray, pair: tuple[str, str], step: float
) -> tuple[np.ndarray, str]:
    """Central differences of ``Q`` over each column's modulus; NaN where the active set or ``Q``'s kind changes."""
    base = sensitivity(params, mu=mu, modulus_pa=E, pair=pair)
    fd = np.full(params.nx, np.nan)
    for j in range(params.nx):
        h = step * max(float(E[:, j].mean()), params.young_modulus_pa * 1e-3)
        ends = []
        for sign in (1.0, -1.0):
            Ej = E.copy()
            Ej[:, j] += sign * h
            ends.append(sensitivity(params, mu=mu, modulus_pa=np.maximum(Ej, 0.0), pair=pair))
        same = all(np.array_equal(e.active, base.active) and e.quantity == base.quantity for e in ends)
        if same and (E[:, j] >= h).all():
            fd[j] = (ends[0].value - ends[1].value) / (2 * h)
    return fd, base.quantity


def _assert_matches(exact: np.ndarray, fd: np.ndarray, rtol: float) -> None:
    """Each column within ``rtol`` of the profile's largest magnitude (the relative error of the profile)."""
    ok = np.isfinite(fd)
    assert ok.any()
    scale = np.abs(exact).max()
    assert scale > 0
    err = np.abs(fd[ok] - exact[ok]).max() / scale
    assert err <= rtol, f"largest deviation {err:.2e} of the profile's scale"


def test_default_pair_of_the_paper_is_disc_and_tilt(paper: ModelParams) -> None:
    assert coalescing_pair(paper) == ("disc", "pad_tilt")
    assert sensitivity(paper, mu=0.3).pair == ("disc", "pad_tilt")


@pytest.mark.parametrize(
    ("preset", "overrides"),
    [("paper-as-printed", {}), ("paper", {"disc_damping_ratio": 0.01}), ("paper", {"chamfer_leading_m": 2e-3})],
)
def test_default_pair_is_the_tracked_branches_of_the_homogeneous_window(preset: str, overrides: dict) -> None:
    """Spec sections 13 and 14: the pair that coalesces first in the homogeneous sweep, by branch name."""
    p = make_params(preset, {"nx": 60, "nz": 10, **overrides})
    window = sweep(p, mu_grid(0.0, 1.0, 0.01)).lock_in[0]
    assert coalescing_pair(p) == window.modes
    s = sensitivity(p, mu=round((window.mu_start + window.mu_end) / 2, 4))
    assert s.pair == window.modes and s.quantity == "growth_rate"


def test_default_pair_without_a_window_is_the_closest_pair(paper: ModelParams) -> None:
    p = paper.replace(nx=60, nz=10, disc_damping_ratio=0.02, pad_damping_ratio=0.02, tilt_damping_ratio=0.02)
    assert not sweep(p, mu_grid(0.0, 1.0, 0.01)).lock_in
    assert coalescing_pair(p) == ("disc", "pad_tilt")


def test_quantity_is_the_gap_outside_and_the_growth_rate_inside_the_window(paper: ModelParams) -> None:
    p = paper.with_grid(60, 10)
    before, inside = sensitivity(p, mu=0.2), sensitivity(p, mu=0.3)
    assert before.quantity == "frequency_gap" and before.value > 0
    assert inside.quantity == "growth_rate" and inside.value > 0
    assert before.modes == inside.modes == (0, 1)


@pytest.mark.parametrize("mu", [0.1, 0.2, 0.27, 0.3, 0.45])
@pytest.mark.parametrize("ratios", [(0.0, 0.0, 0.0), (0.01, 0.0, 0.0), (0.004, 0.01, 0.02)])
def test_paper_sensitivity_matches_finite_differences(paper: ModelParams, mu: float, ratios) -> None:
    zd, zp, zt = ratios
    p = paper.replace(nx=40, nz=5, disc_damping_ratio=zd, pad_damping_ratio=zp, tilt_damping_ratio=zt)
    E = sample_cell_modulus(p, 300e6, 2e-3, np.random.default_rng(7))
    s = sensitivity(p, mu=mu, modulus_pa=E)
    assert s.separation > 1e-3
    fd, quantity = _finite_differences(p, mu, E, s.pair, 1e-4)
    assert quantity == s.quantity
    _assert_matches(s.column_sensitivity_per_pa, fd, 1e-5)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    params=PARAMS,
    kind=st.sampled_from(["homogeneous", "lognormal", "gradient", "patch"]),
    seed=st.integers(0, 2**32 - 1),
    mu=st.floats(0.0, 1.0),
    ratios=st.tuples(*(st.sampled_from([0.0, 0.0, 1e-3, 0.01, 0.05]) for _ in range(3))),
    pair=st.sampled_from([None, ("disc", "pad_tilt"), ("disc", "pad_translation"), ("pad_translation", "pad_tilt")]),
    chamfers=st.tuples(st.sampled_from([0.0, 0.0, 0.1, 0.3]), st.sampled_from([0.0, 0.0, 0.1, 0.3])),
)
def test_sensitivity_matches_finite_differences_on_random_states(
    params, kind, seed, mu, ratios, pair, chamfers
) -> None:
    p = params.replace(
        nx=min(params.nx, 16),
        nz=min(params.nz, 6),
        disc_damping_ratio=ratios[0],
        pad_damping_ratio=ratios[1],
        tilt_damping_ratio=ratios[2],
        chamfer_leading_m=chamfers[0] * params.pad_length_m,
        chamfer_trailing_m=chamfers[1] * params.pad_length_m,
    )
    E = _field(p, kind, seed)
    try:
        s = sensitivity(p, mu=mu, modulus_pa=E, pair=pair)
    except NoContactError:
        assume(False)
        raise
    assume(s.separation > 1e-3)
    assume(np.abs(s.column_sensitivity_per_pa).max() > 0)
    fd, quantity = _finite_differences(p, mu, E, s.pair, 1e-5 if s.separation < 1e-2 else 1e-4)
    assert quantity == s.quantity
    assume(np.isfinite(fd).any())
    _assert_matches(s.column_sensitivity_per_pa, fd, 1e-5)


def test_inactive_columns_have_zero_sensitivity(paper: ModelParams) -> None:
    p = paper.with_grid(60, 10)
    s = sensitivity(p, mu=0.5)  # the contact has shortened from the trailing edge
    assert not s.active.all() and s.active[0]
    assert np.all(s.column_sensitivity_per_pa[~s.active] == 0.0)
    assert np.all(s.column_sensitivity_per_pa[s.active] != 0.0)


def test_json_contract(paper: ModelParams) -> None:
    p = paper.with_grid(60, 10)
    d = sensitivity(p, mu=0.3, pair="disc,pad_tilt").to_dict()
    assert list(d) == ["mu", "quantity", "pair", "value", "column_sensitivity_per_pa", "active"]
    assert d["mu"] == 0.3 and d["quantity"] == "growth_rate" and d["pair"] == ["disc", "pad_tilt"]
    assert len(d["column_sensitivity_per_pa"]) == len(d["active"]) == 60
    assert all(isinstance(v, float) for v in d["column_sensitivity_per_pa"])
    assert all(isinstance(v, bool) for v in d["active"])
    assert math.isfinite(d["value"])


@pytest.mark.parametrize("pair", ["disc", "disc,disc", "disc,wheel", ("disc",), 3, "disc,pad_tilt,pad_translation"])
def test_bad_pairs_are_rejected(paper: ModelParams, pair: object) -> None:
    with pytest.raises(InvalidParameterError, match="pair"):
        sensitivity(paper.with_grid(10, 2), mu=0.3, pair=pair)  # type: ignore[arg-type]


def test_bad_mu_is_rejected(paper: ModelParams) -> None:
    with pytest.raises(InvalidParameterError, match="mu"):
        sensitivity(paper.with_grid(10, 2), mu=-0.1)


def test_stiffening_the_zones_that_shorten_the_gap_moves_the_pair_into_lock_in() -> None:
    """The profile predicts a finite change: stiffening along the profile closes the gap at mu = 0.25."""
    p = make_params("paper", {"nx": 60, "nz": 10})
    s = sensitivity(p, mu=0.25)
    assert s.quantity == "frequency_gap"
    direction = -np.sign(s.column_sensitivity_per_pa)  # lowers the gap
    E = np.full((p.nz, p.nx), p.young_modulus_pa) * (1 + 0.01 * direction)[None, :]
    moved = sensitivity(p, mu=0.25, modulus_pa=E, pair=s.pair)
    predicted = s.value + (s.column_sensitivity_per_pa * 0.01 * direction * p.young_modulus_pa).sum()
    assert moved.value < s.value
    np.testing.assert_allclose(moved.value, predicted, rtol=0.05)


def test_columns_without_springs_are_inactive_and_insensitive(paper: ModelParams) -> None:
    """Chamfers and a slot (spec section 12) remove columns: never active, zero derivative (the model ignores them)."""
    p = paper.replace(nx=40, nz=5, chamfer_leading_m=1.6e-3, chamfer_trailing_m=0.8e-3, slot_width_m=2e-3)
    removed = ~p.spring_columns
    assert removed.sum() == 5 and removed[:2].all() and removed[-1]  # 2 leading, 1 trailing, 2 in the slot
    for mu in (0.2, 0.3):
        s = sensitivity(p, mu=mu)
        assert not s.active[removed].any()
        assert np.all(s.column_sensitivity_per_pa[removed] == 0.0)
        assert np.all(s.column_sensitivity_per_pa[s.active] != 0.0)
        E = np.full((p.nz, p.nx), p.young_modulus_pa)
        fd, quantity = _finite_differences(p, mu, E, s.pair, 1e-4)
        assert quantity == s.quantity
        assert np.all(fd[removed] == 0.0)  # the model does not see these columns
        _assert_matches(s.column_sensitivity_per_pa, fd, 1e-5)
