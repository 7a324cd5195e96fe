"""Pad geometry (spec section 12): chamfers and a slot remove columns of springs."""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import InvalidParameterError, ModelParams, analyse, make_params, solve_equilibrium_batch
from squeal_model.fields import column_stiffness, homogeneous_field


def test_defaults_keep_every_column(paper: ModelParams) -> None:
    assert paper.spring_columns.all() and not paper.has_removed_columns
    assert (paper.chamfer_leading_m, paper.chamfer_trailing_m, paper.slot_width_m, paper.slot_position_m) == (0,) * 4


def test_chamfers_and_slot_remove_the_columns_whose_centres_lie_inside(paper: ModelParams) -> None:
    # dx = 0.1 mm: centres at 0.05, 0.15, ... mm from the leading edge
    p = paper.replace(chamfer_leading_m=1e-3, chamfer_trailing_m=0.52e-3)
    mask = p.spring_columns
    assert not mask[:10].any() and mask[10]
    assert not mask[-5:].any() and mask[-6]
    assert mask.sum() == 300 - 15
    s = paper.replace(slot_width_m=2e-3)  # centred: |s - 15 mm| < 1 mm
    removed = np.flatnonzero(~s.spring_columns)
    np.testing.assert_array_equal(removed, np.arange(140, 160))
    off = paper.replace(slot_width_m=1e-3, slot_position_m=5e-3)  # 19.5 ... 20.5 mm
    np.testing.assert_array_equal(np.flatnonzero(~off.spring_columns), np.arange(195, 205))


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"chamfer_leading_m": -1e-3}, "chamfer_leading_m"),
        ({"chamfer_trailing_m": -1e-6}, "chamfer_trailing_m"),
        ({"slot_width_m": -2e-3}, "slot_width_m"),
        ({"slot_position_m": float("inf")}, "slot_position_m"),
        ({"chamfer_leading_m": 0.030}, "chamfer_leading_m"),
        ({"chamfer_leading_m": 0.015, "chamfer_trailing_m": 0.015}, "chamfer_leading_m"),
        ({"slot_width_m": 0.061}, "slot_width_m"),
    ],
)
def test_invalid_geometry_names_the_problem(paper: ModelParams, changes: dict[str, float], name: str) -> None:
    with pytest.raises(InvalidParameterError) as err:
        paper.replace(**changes)
    assert err.value.name == name


def test_geometry_through_make_params() -> None:
    p = make_params("paper", {"chamfer_trailing_m": 2e-3})
    assert p.spring_columns.sum() == 280


@pytest.mark.parametrize(
    "changes",
    [{"chamfer_leading_m": 3e-3}, {"chamfer_trailing_m": 4e-3}, {"slot_width_m": 3e-3, "slot_position_m": -2e-3}],
)
def test_removed_columns_equal_springless_columns(paper: ModelParams, changes: dict[str, float]) -> None:
    """A chamfer or slot is the same as zero stiffness in those columns: equilibrium and modes agree."""
    p = paper.replace(**changes)
    E = homogeneous_field(paper)
    E[:, ~p.spring_columns] = 0.0
    for mu in (0.2, 0.3, 0.45):
        a = analyse(p, mu=mu)
        b = analyse(paper, mu=mu, modulus_pa=E)
        np.testing.assert_allclose(a.equilibrium.q, b.equilibrium.q, rtol=1e-10)
        np.testing.assert_allclose([m.frequency_hz for m in a.modes], [m.frequency_hz for m in b.modes], rtol=1e-10)
        assert a.unstable == b.unstable
        # no pressure in the removed zone; the contact length counts spring columns only
        assert (a.equilibrium.pressure_pa[:, ~p.spring_columns] == 0).all()
        run = np.zeros(p.nx, dtype=bool)
        run[a.equilibrium.active_start : a.equilibrium.active_stop] = True
        assert a.equilibrium.contact_length_m == pytest.approx((run & p.spring_columns).sum() * p.dx_m)
        # force balance: the contact force equals the springs' compression over the spring columns
        k = column_stiffness(p, homogeneous_field(p)) * p.spring_columns
        delta = a.equilibrium.compression_m
        assert a.equilibrium.normal_force_n == pytest.approx(float((k * np.clip(delta, 0, None))[run].sum()))


def test_slot_shortens_the_contact_length(paper: ModelParams) -> None:
    full = analyse(paper, mu=0.3).equilibrium
    slotted = analyse(paper.replace(slot_width_m=2e-3), mu=0.3).equilibrium
    assert slotted.contact_length_m < full.contact_length_m
    assert slotted.max_pressure_pa > full.max_pressure_pa  # the same load on fewer springs


def test_batch_solver_applies_the_geometry(paper: ModelParams) -> None:
    p = paper.replace(chamfer_leading_m=2e-3)
    k = np.broadcast_to(column_stiffness(paper, homogeneous_field(paper)), (3, paper.nx))
    eq = solve_equilibrium_batch(p, k, 0.3)
    ref = solve_equilibrium_batch(paper, k * p.spring_columns, 0.3)
    np.testing.assert_allclose(eq.q, ref.q, rtol=1e-12)
    assert (eq.contact_columns(p) <= eq.active_columns).all()
    assert (eq.contact_columns(p) == (p.spring_columns[eq.start[0] : eq.stop[0]]).sum()).all()
