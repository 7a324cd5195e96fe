"""Spec section 12: a column centre exactly on a chamfer or slot boundary is decided by the rule, not by round-off.

A column is cut only when its centre lies strictly within the chamfer length of its edge, or strictly
inside the slot; a centre exactly on the boundary keeps its springs, at either edge and either side of
the slot alike.
"""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import ModelParams


def _cut(p: ModelParams) -> np.ndarray:
    return np.flatnonzero(~p.spring_columns)


@pytest.mark.parametrize("edge_mm", [0.05, 0.15, 1.05, 3.05, 2.95, 7.35])
def test_a_centre_on_a_chamfer_boundary_keeps_its_springs_at_both_edges(paper: ModelParams, edge_mm: float) -> None:
    # dx = 0.1 mm: the centre of column j lies (j + 0.5) dx from the leading edge, and of column
    # nx - 1 - j as far from the trailing edge; edge_mm is exactly a centre
    j = round(edge_mm / 0.1 - 0.5)
    p = paper.replace(chamfer_leading_m=edge_mm * 1e-3, chamfer_trailing_m=edge_mm * 1e-3)
    cut = _cut(p)
    np.testing.assert_array_equal(cut, np.r_[np.arange(j), np.arange(p.nx - j, p.nx)])
    # the same length on one edge alone cuts that edge the same way
    lead = _cut(paper.replace(chamfer_leading_m=edge_mm * 1e-3))
    trail = _cut(paper.replace(chamfer_trailing_m=edge_mm * 1e-3))
    np.testing.assert_array_equal(lead, np.arange(j))
    np.testing.assert_array_equal(trail, np.arange(p.nx - j, p.nx))


@pytest.mark.parametrize("k", [1, 2, 3, 10, 17])
def test_a_centre_on_a_slot_boundary_keeps_its_springs_on_both_sides(paper: ModelParams, k: int) -> None:
    # dx = 0.1 mm. A slot centred on column 150's centre (x = c + 0.05 mm) of width 2 k dx has its
    # edges exactly on the centres of columns 150 - k and 150 + k: only those between are cut
    p = paper.replace(slot_width_m=2 * k * 0.1e-3, slot_position_m=0.05e-3)
    np.testing.assert_array_equal(_cut(p), np.arange(150 - k + 1, 150 + k))
    # centred between columns 149 and 150 (x = c), width (2 k + 1) dx: edges on the centres of
    # columns 149 - k and 150 + k
    q = paper.replace(slot_width_m=(2 * k + 1) * 0.1e-3)
    np.testing.assert_array_equal(_cut(q), np.arange(150 - k, 150 + k))


def test_just_past_a_centre_cuts_it(paper: ModelParams) -> None:
    p = paper.replace(chamfer_leading_m=3.05e-3 * (1 + 1e-6), chamfer_trailing_m=3.05e-3 * (1 + 1e-6))
    np.testing.assert_array_equal(_cut(p), np.r_[np.arange(31), np.arange(p.nx - 31, p.nx)])
