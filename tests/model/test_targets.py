"""Every validation target of spec section 8, as a test.

The homogeneous targets are cheap and always run. The Monte-Carlo ones use the
paper's 1000 samples per study point and are marked ``slow`` (CI runs them);
they share one :class:`StudyCache`, so each study point is computed once.

The ``paper`` preset passes every target: none is marked as expected to fail.
"""

from __future__ import annotations

import pytest

from squeal_model import ModelParams, Sweep, analyse, make_params
from squeal_model.paper.calibration import residuals
from squeal_model.paper.campaign import (
    DEFAULT_SAMPLES,
    StudyCache,
    campaign_keys,
    homogeneous_sweep,
    patch_sweep_keys,
    sigma_sweep_keys,
)
from squeal_model.paper.targets import (
    TARGET,
    TARGETS,
    TargetResult,
    dispersion_diagnostic,
    homogeneous_frequency_targets,
    homogeneous_pressure_targets,
    homogeneous_stability_targets,
    local_pressure_targets,
    mu06_targets,
    pad_translation_mode,
    patch_size_targets,
    sigma1000_frequency_targets,
    sigma_sweep_targets,
    small_patch_pressure_targets,
    tilt_trend_targets,
)


def _passes(result: TargetResult) -> None:
    assert result.passed, f"{result.name}: ours {result.ours}; paper {result.paper}; acceptance {result.acceptance}"


def _one(results: list[TargetResult], fragment: str) -> TargetResult:
    matches = [r for r in results if fragment in r.name]
    assert len(matches) == 1, [r.name for r in results]
    return matches[0]


@pytest.fixture(scope="module")
def homogeneous_sweep_result(paper: ModelParams) -> Sweep:
    return homogeneous_sweep(paper)


# -- homogeneous pad (fast) --------------------------------------------------------------


def test_pad_translation_frequency_at_mu_03(paper: ModelParams) -> None:
    _passes(_one(homogeneous_frequency_targets(paper), "pad translation"))


def test_coalesced_pair_frequency_at_mu_03(paper: ModelParams) -> None:
    _passes(_one(homogeneous_frequency_targets(paper), "pair"))


@pytest.mark.parametrize("mu", ["0.2", "0.6"])
def test_stable_at_mu(paper: ModelParams, homogeneous_sweep_result: Sweep, mu: str) -> None:
    results = homogeneous_stability_targets(paper, sweep_result=homogeneous_sweep_result)
    _passes(_one(results, f"mu = {mu}:"))


def test_lock_in_window_contains_03(paper: ModelParams, homogeneous_sweep_result: Sweep) -> None:
    _passes(_one(homogeneous_stability_targets(paper, sweep_result=homogeneous_sweep_result), "lock-in window"))


def test_tilt_frequency_falls_with_mu(paper: ModelParams, homogeneous_sweep_result: Sweep) -> None:
    _passes(_one(tilt_trend_targets(paper, sweep_result=homogeneous_sweep_result), "tilt frequency"))


def test_contact_shortens_from_trailing_edge(paper: ModelParams, homogeneous_sweep_result: Sweep) -> None:
    _passes(_one(tilt_trend_targets(paper, sweep_result=homogeneous_sweep_result), "contact length"))


def test_disc_frequency_barely_moves(paper: ModelParams, homogeneous_sweep_result: Sweep) -> None:
    _passes(_one(tilt_trend_targets(paper, sweep_result=homogeneous_sweep_result), "disc frequency"))


def test_pressure_maximum_at_leading_edge(paper: ModelParams) -> None:
    _passes(_one(homogeneous_pressure_targets(paper), "location"))


def test_maximum_pressure_value(paper: ModelParams) -> None:
    _passes(_one(homogeneous_pressure_targets(paper), "maximum pressure"))


def test_targets_can_fail() -> None:
    # the printed K_d and J give no lock-in at mu = 0.3: the pair target must say so
    results = homogeneous_frequency_targets(make_params("paper-as-printed"))
    assert not _one(results, "pair").passed
    heavy = make_params("paper", {"pad_mass_kg": 0.2})
    assert not _one(homogeneous_frequency_targets(heavy), "pad translation").passed
    keys = {"key", "name", "paper", "ours", "acceptance", "passed", "deviation"}
    assert all(set(r.to_dict()) == keys for r in results)


def test_one_table_drives_the_report_and_the_calibration() -> None:
    # every evaluated target is a row of TARGETS, in the table's order
    assert [t.key for t in TARGETS] == list(TARGET)
    # the calibration fits the table's bands and picks the pad translation as the targets do (participation),
    # also where the pad translation is not the highest mode (a heavy pad)
    heavy = make_params("paper", {"pad_mass_kg": 0.2})
    target = _one(homogeneous_frequency_targets(heavy), "pad translation")
    residual = next(r for r in residuals(heavy, monte_carlo=False) if r.name == target.name)
    translation = pad_translation_mode(analyse(heavy, mu=0.3))
    assert residual.value == translation.frequency_hz
    band = TARGET["pad_translation_hz"]
    assert (residual.low, residual.high) == (band.low, band.high)
    assert target.deviation == band.deviation(translation.frequency_hz)


def test_deviation_wording() -> None:
    assert TARGET["pad_translation_hz"].deviation(7714.0 * 1.01) == "+1.00 %"
    assert TARGET["fraction_sigma_1000"].deviation(0.56) == "+26.0 points (+86.67 %)"
    assert TARGET["range_tilt_hz"].deviation((4035.0, 4387.0 * 0.98)) == "+0.00 %, -2.00 %"
    assert TARGET["tilt_trend"].deviation(None) == "–"


def test_pressure_maps_converge_to_homogeneous(paper: ModelParams) -> None:
    _passes(small_patch_pressure_targets(paper)[0])


def test_campaign_points_are_unique() -> None:
    keys = campaign_keys()
    assert len(keys) == len(set(keys))
    assert set(sigma_sweep_keys()) <= set(keys)
    for mu in (0.2, 0.3, 0.6):
        assert set(patch_sweep_keys(mu)) <= set(keys)
    assert 300 <= len(keys) <= 360


def test_study_cache_computes_each_point_once(small: ModelParams) -> None:
    cache = StudyCache(small, samples=40, seed=3)
    first = cache.result(0.3, 500.0, 1.5)
    cache.compute([(0.3, 500.0, 1.5), (0.3, 500.0, 1.5000000000001)])
    assert len(cache) == 1
    assert cache.result(0.3, 500.0, 1.5) is first


def test_study_cache_workers_do_not_change_results(small: ModelParams) -> None:
    keys = [(0.3, 700.0, 2.0), (0.3, 1000.0, 5.0), (0.2, 1000.0, 0.1)]
    one = StudyCache(small, samples=64, seed=11).results(keys)
    two = StudyCache(small, samples=64, seed=11, workers=2).results(keys)
    for a, b in zip(one, two, strict=True):
        assert a.unstable == b.unstable
        assert (a.frequency_hz == b.frequency_hz).all()


# -- Monte-Carlo, 1000 samples per point (slow) ------------------------------------------


@pytest.fixture(scope="module")
def studies(paper: ModelParams) -> StudyCache:
    cache = StudyCache(paper, samples=DEFAULT_SAMPLES)
    cache.compute(sigma_sweep_keys() + patch_sweep_keys(0.3) + patch_sweep_keys(0.6))
    return cache


@pytest.mark.slow
def test_all_unstable_for_sigma_near_zero(paper: ModelParams, studies: StudyCache) -> None:
    _passes(_one(sigma_sweep_targets(paper, studies=studies), "sigma near 0"))


@pytest.mark.slow
def test_first_stable_cases_between_30_and_200_mpa(paper: ModelParams, studies: StudyCache) -> None:
    _passes(_one(sigma_sweep_targets(paper, studies=studies), "first stable"))


@pytest.mark.slow
def test_unstable_fraction_falls_with_sigma(paper: ModelParams, studies: StudyCache) -> None:
    _passes(_one(sigma_sweep_targets(paper, studies=studies), "vs sigma"))


@pytest.mark.slow
def test_unstable_fraction_at_1000_mpa(paper: ModelParams, studies: StudyCache) -> None:
    _passes(_one(sigma_sweep_targets(paper, studies=studies), "sigma = 1000 MPa"))


@pytest.mark.slow
@pytest.mark.parametrize(
    "mode",
    ["pad tilt", "disc", "pad translation"],
)
def test_frequency_ranges_at_1000_mpa(paper: ModelParams, studies: StudyCache, mode: str) -> None:
    _passes(_one(sigma1000_frequency_targets(paper, studies=studies), f": {mode} frequency"))


@pytest.mark.slow
def test_range_mismatch_is_the_contact_stiffness_spread(paper: ModelParams, studies: StudyCache) -> None:
    """What docs/calibration.md states about the two failing ranges.

    At the paper's condition our pad-translation range (set by the total contact
    stiffness, not by the calibrated parameters) is about twice as wide as the
    paper's; at half the stiffness spread (sigma halved, or patches 0.7 mm) every
    range end lies within ±3 % of the paper's.
    """
    paper_condition, half_sigma, small_patch = dispersion_diagnostic(paper, studies=studies)
    assert (paper_condition.sigma_mpa, paper_condition.patch_mm) == (1000.0, 1.5)
    assert paper_condition.translation_width_ratio > 1.7
    assert paper_condition.worst_end_pct > 3.0
    for row in (half_sigma, small_patch):
        assert 0.75 < row.translation_width_ratio < 1.3, row
        assert row.worst_end_pct < 3.0, row


@pytest.mark.slow
@pytest.mark.parametrize("patch", ["patch 5 mm", "patch 0.4 mm", "patches <= 0.05 mm"])
def test_unstable_fraction_vs_patch_size_at_500_mpa(paper: ModelParams, studies: StudyCache, patch: str) -> None:
    _passes(_one(patch_size_targets(paper, studies=studies), patch))


@pytest.mark.slow
def test_local_pressure_at_1000_mpa_patch_2mm(paper: ModelParams) -> None:
    _passes(local_pressure_targets(paper)[0])


@pytest.mark.slow
def test_no_unstable_case_at_mu_06(paper: ModelParams, studies: StudyCache) -> None:
    _passes(mu06_targets(paper, studies=studies)[0])


def test_study_cache_reports_progress(small: ModelParams) -> None:
    calls: list[tuple[int, int]] = []
    cache = StudyCache(small, samples=8)
    cache.compute([(0.3, 100.0, 1.0), (0.3, 200.0, 1.0)], progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 2), (2, 2)]
    cache.compute([(0.3, 100.0, 1.0)], progress=lambda done, total: calls.append((done, total)))
    assert len(calls) == 2  # nothing left to compute
