"""Spec section 14 (amendment of 2026-12-18): window ends, names and branches do not depend on the step.

The cases of issue 20: the paper-as-printed preset's two windows and the gap between them, damping on
the pad or the tilt (a gap near 0.418), windows 0.017-0.026 wide that a step of 0.05 lost (a 2 mm slot,
a patch field, a correlated field), a damped pair whose branches were swapped at a coalescence (disc
damping), the window at the top of the range that pad or tilt damping opens, and a comparison with a
sweep of step 1e-5.

The reference branches of these tests are made here, independently of the tracker: on a sweep fine
enough that each root moves much less than its distance to the others, the continuation of a branch
is the nearest root at the next point.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from squeal_model import CorrelatedField, ModelParams, PatchField, Sweep, analyse, make_params, mu_grid, sweep
from squeal_model.field_source import resolve_field
from squeal_model.paper.campaign import figure3_sweep

STEPS = (0.001, 0.01, 0.05)


def _windows(s: Sweep) -> list[tuple[float, float, tuple[str, ...]]]:
    return [(w.mu_start, w.mu_end, w.modes) for w in s.lock_in]


def _roots(s: Sweep) -> np.ndarray:
    return s.growth_rate_per_s + 2j * np.pi * s.frequency_hz


def _nearest_root_branches(s: Sweep) -> tuple[np.ndarray, list[float]]:
    """``(n, 3)`` sorted-mode index of each branch, followed by the nearest root from the first point.

    Where the nearest root is not clearly the nearest (a jump of the contact's active set next to a
    near coalescence: continuity does not decide), the sweep's own match is taken; those friction
    coefficients are returned.
    """
    roots = _roots(s)
    out = np.empty((len(s), 3), dtype=np.int64)
    out[0] = [0, 1, 2]
    undecided = []
    for t in range(1, len(s)):
        d = np.abs(roots[t][None, :] - roots[t - 1, out[t - 1]][:, None])  # (branch, mode)
        nearest = np.argsort(d, axis=1)
        clear = d[np.arange(3), nearest[:, 0]] < 0.6 * d[np.arange(3), nearest[:, 1]]
        if clear.all() and len(set(nearest[:, 0].tolist())) == 3:
            out[t] = nearest[:, 0]
        else:
            undecided.append(float(s.mu[t]))
            own = {int(s.branch_mode[t - 1, b]): int(s.branch_mode[t, b]) for b in range(3)}
            out[t] = [own[int(m)] for m in out[t - 1]]
    return out, undecided


def _stable_at(params: ModelParams, mu: float, modulus: np.ndarray | None = None) -> bool:
    return not analyse(params, mu=mu, modulus_pa=modulus).unstable


def _check_edges(params: ModelParams, s: Sweep, modulus: np.ndarray | None = None) -> None:
    """Each window's ends are unstable and the lattice points just outside them are stable."""
    for w in s.lock_in:
        assert not _stable_at(params, w.mu_start, modulus) and not _stable_at(params, w.mu_end, modulus)
        if not w.open_start:
            assert _stable_at(params, round(w.mu_start - 1e-4, 12), modulus)
        if not w.open_end:
            assert _stable_at(params, round(w.mu_end + 1e-4, 12), modulus)


def _by_step(params: ModelParams, modulus: np.ndarray | None = None) -> dict[float, Sweep]:
    return {step: sweep(params, mu_grid(0.05, 1.0, step), modulus_pa=modulus) for step in STEPS}


def test_paper_as_printed_two_windows_and_the_gap_at_every_step() -> None:
    # before: one window 0.1848-0.3845 at step 0.01 and one merged 0.1848-0.3862 at 0.05
    p = make_params("paper-as-printed")
    sweeps = _by_step(p)
    windows = {step: _windows(s) for step, s in sweeps.items()}
    assert windows[0.01] == windows[0.001] == windows[0.05], windows
    (a0, a1, names_a), (b0, b1, names_b) = windows[0.001]
    assert (a0, a1, b0, b1) == pytest.approx((0.1848, 0.3845, 0.3852, 0.3862), abs=1e-12)
    assert names_a == names_b
    _check_edges(p, sweeps[0.05])
    assert _stable_at(p, 0.5 * (a1 + b0))  # the gap is stable


@pytest.mark.parametrize("damped", ["pad_damping_ratio", "tilt_damping_ratio"])
def test_pad_or_tilt_damping_keeps_the_gap_near_0418_at_every_step(paper: ModelParams, damped: str) -> None:
    p = paper.replace(**{damped: 0.01})
    sweeps = _by_step(p)
    windows = {step: _windows(s) for step, s in sweeps.items()}
    assert windows[0.01] == windows[0.001] == windows[0.05], windows
    ends = [(w0, w1) for w0, w1, _ in windows[0.05]]
    # the first window ends at 0.4174, the next starts at 0.4181: a stable gap 0.4175-0.4180
    gap = [(e0, s1) for (_, e0), (s1, _) in itertools.pairwise(ends) if 0.41 < e0 < 0.42]
    assert gap[0] == pytest.approx((0.4174, 0.4181), abs=1e-12)
    for mu in (0.4175, 0.4180):
        assert _stable_at(p, mu)
    _check_edges(p, sweeps[0.05])


def _slot(paper: ModelParams) -> tuple[ModelParams, np.ndarray | None]:
    return paper.replace(slot_width_m=2e-3), None


def _patches(paper: ModelParams) -> tuple[ModelParams, np.ndarray | None]:
    return paper, resolve_field(paper, PatchField(sigma_pa=500e6, patch_m=1.5e-3, seed=3))


def _correlated(paper: ModelParams) -> tuple[ModelParams, np.ndarray | None]:
    field = CorrelatedField(sigma_pa=500e6, kernel="squared-exponential", correlation_m=1e-3, seed=2)
    return paper, resolve_field(paper, field)


@pytest.mark.parametrize(
    "case", [_slot, _patches, _correlated], ids=["slot-2mm", "patch-1.5mm-seed3", "sqexp-1mm-seed2"]
)
def test_narrow_windows_are_found_at_step_005(paper: ModelParams, case: object) -> None:
    # before: step 0.05 found no window at all in these three (0.017-0.026 wide at step 0.001)
    p, modulus = case(paper)  # type: ignore[operator]
    sweeps = _by_step(p, modulus)
    windows = {step: _windows(s) for step, s in sweeps.items()}
    assert windows[0.05] == windows[0.01] == windows[0.001], windows
    ((start, end, names),) = windows[0.05]
    assert 0.015 < end - start < 0.03 and names == ("disc", "pad_tilt")
    _check_edges(p, sweeps[0.05], modulus)


def test_disc_damping_branches_are_continuous_through_the_near_coalescence(paper: ModelParams) -> None:
    # before: at step 0.001 the disc branch's growth rate jumped from -579 to +308 1/s between mu 0.293
    # and 0.294, pad_tilt's the other way: the pair was kept in frequency order
    p = paper.replace(disc_damping_ratio=0.01)
    s = sweep(p, mu_grid(0.05, 1.0, 0.001))
    i = int(np.argmin(np.abs(s.mu - 0.293)))
    assert s.mu[i : i + 2] == pytest.approx([0.293, 0.294])
    for name in ("disc", "pad_tilt"):
        g = s.branch(name, s.growth_rate_per_s)[i : i + 2]
        assert abs(g[1] - g[0]) < 20, (name, g)
    disc = s.branch("disc", s.growth_rate_per_s)[i : i + 2]
    tilt = s.branch("pad_tilt", s.growth_rate_per_s)[i : i + 2]
    assert (disc < -500).all() and (tilt > 250).all()  # the damped disc mode stays damped
    # every step of every branch goes to the nearest root (step 0.001 is fine enough here)
    reference, undecided = _nearest_root_branches(s)
    assert undecided == []
    np.testing.assert_array_equal(s.branch_mode, reference)


@pytest.mark.parametrize("damped", ["pad_damping_ratio", "tilt_damping_ratio"])
def test_the_top_window_is_named_by_the_continuous_branches(paper: ModelParams, damped: str) -> None:
    # before: the disc branch left the first window with the tilt mode (frequency order) and ended at
    # 234 Hz; the 0.8967-1 window was then named disc + pad_tilt with "disc" a 234 Hz tilt-translation mode.
    # Continuous branches: the tilt branch falls to ~230 Hz; the disc branch keeps its 4.37 kHz disc
    # mode past the first window and veers with the pad translation near mu = 0.65 (550 Hz apart at
    # the closest, characters exchanged smoothly over 0.60-0.72), so at the top of the range the 4.45 kHz
    # disc-like mode is on the branch that started as pad translation.
    p = paper.replace(**{damped: 0.01})
    s = sweep(p, mu_grid(0.05, 1.0, 0.001))
    top = s.lock_in[-1]
    assert (top.mu_start, top.mu_end) == pytest.approx((0.8967, 1.0), abs=1e-12) and top.open_end
    fine = sweep(p, mu_grid(0.05, 1.0, 1e-4))
    reference, undecided = _nearest_root_branches(fine)
    assert len(undecided) <= 2, undecided
    at = np.searchsorted(fine.mu, s.mu - 1e-12)
    np.testing.assert_array_equal(s.branch_mode, reference[at])
    i = int(np.argmin(np.abs(s.mu - 0.95)))
    f = {n: float(s.branch(n, s.frequency_hz)[i]) for n in s.branch_names}
    assert f["pad_tilt"] < 300 and 1900 < f["disc"] < 2400 and 4400 < f["pad_translation"] < 4500
    after_first = int(np.argmin(np.abs(s.mu - 0.45)))
    assert s.participation[after_first, s.branch_mode[after_first, s.branch_names.index("disc")], 0] > 0.9
    unstable = int(np.argmax(s.growth_rate_per_s[i]))
    unstable_branch = s.branch_names[list(s.branch_mode[i]).index(unstable)]
    assert unstable_branch in top.modes and top.modes == ("disc", "pad_tilt")


def test_a_damped_sweep_equals_a_step_1e5_sweep(paper: ModelParams) -> None:
    # a narrow range around the disc-damped pair's near coalescence and its windows' ends
    p = paper.replace(disc_damping_ratio=0.01)
    lo, hi = 0.17, 0.42
    fine = sweep(p, mu_grid(lo, hi, 1e-5))
    reference, undecided = _nearest_root_branches(fine)
    assert undecided == []
    np.testing.assert_array_equal(fine.branch_mode, reference)
    runs = np.flatnonzero(np.diff(np.r_[0, fine.unstable.astype(np.int8), 0]))
    for step in (0.05, 0.01, 0.001):
        s = sweep(p, mu_grid(lo, hi, step))
        assert _windows(s) == _windows(fine), step
        at = np.searchsorted(fine.mu, s.mu - 1e-12)
        assert np.abs(fine.mu[at] - s.mu).max() < 1e-9
        np.testing.assert_array_equal(s.branch_mode, fine.branch_mode[at])
    # the windows are the runs of unstable points of the 1e-5 sweep, ends located to 1e-4
    wide = [(fine.mu[a], fine.mu[b - 1]) for a, b in zip(runs[::2], runs[1::2], strict=True)]
    wide = [(a, b) for a, b in wide if b - a >= 1e-4]
    assert len(wide) == len(fine.lock_in) >= 2
    for (a, b), w in zip(wide, fine.lock_in, strict=True):
        assert w.mu_start - 1e-4 < a <= w.mu_start + 1e-12 and w.mu_end - 1e-12 <= b < w.mu_end + 1e-4


def test_figure_3_colours_the_continuous_branches(paper: ModelParams) -> None:
    # before: past the window the disc branch was the falling tilt mode (frequency order kept)
    coarse = sweep(paper, mu_grid(0.1, 1.0, 0.01))
    s = figure3_sweep(paper, coarse)
    i = int(np.argmin(np.abs(s.mu - 0.35)))
    disc, tilt = (s.branch_mode[i, s.branch_names.index(n)] for n in ("disc", "pad_tilt"))
    assert s.participation[i, disc, 0] > 0.9 and s.participation[i, tilt, 2] > 0.6
    assert s.frequency_hz[i, tilt] < s.frequency_hz[i, disc]


def test_a_finer_precision_bisects_the_lattice_and_a_coarser_one_is_divided() -> None:
    p = make_params("paper-as-printed")
    base = sweep(p, mu_grid(0.05, 1.0, 0.05))
    fine = sweep(p, mu_grid(0.05, 1.0, 0.05), precision=1e-5)
    assert len(fine.lock_in) == len(base.lock_in) == 2
    for w, v in zip(fine.lock_in, base.lock_in, strict=True):
        for edge in (w.mu_start, w.mu_end):
            assert edge == pytest.approx(round(edge / 1e-5) * 1e-5, abs=1e-12)
        assert v.mu_start - 1e-4 < w.mu_start <= v.mu_start and v.mu_end <= w.mu_end < v.mu_end + 1e-4
        assert not _stable_at(p, w.mu_start) and _stable_at(p, round(w.mu_start - 1e-5, 12))
        assert not _stable_at(p, w.mu_end) and _stable_at(p, round(w.mu_end + 1e-5, 12))
    # a precision of 1e-3 still finds the 1e-3-wide second window, its ends on the 1e-4 lattice
    coarse = sweep(p, mu_grid(0.05, 1.0, 0.05), precision=1e-3)
    assert _windows(coarse) == _windows(base)
