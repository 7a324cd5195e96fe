"""Monte-Carlo engine: reproducibility, chunking, workers, progress, cancellation, Wilson interval."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import scipy.stats

from squeal_model import (
    CancelledError,
    InvalidParameterError,
    StudyPoint,
    make_params,
    run_study,
    sample_range,
    summarise,
    wilson_interval,
)

POINT = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=1000, seed=12)


@pytest.fixture(scope="module")
def coarse():
    return make_params("paper", {"nx": 30, "nz": 20})


@pytest.fixture(scope="module")
def reference_result(coarse):
    return run_study(coarse, POINT, batch_size=1000)


def assert_same_study(a, b, rtol: float = 1e-12) -> None:
    """Identical counts and interval; statistics and samples equal to round-off."""
    da, db = a.to_dict(), b.to_dict()
    assert (da["samples"], da["unstable"], da["ci95"]) == (db["samples"], db["unstable"], db["ci95"])
    np.testing.assert_array_equal(a.unstable_mask, b.unstable_mask)
    np.testing.assert_allclose(a.frequency_hz, b.frequency_hz, rtol=rtol)
    for ma, mb in zip(da["modes"], db["modes"], strict=True):
        assert ma["frequency_hz"].keys() == mb["frequency_hz"].keys()
        for key, value in ma["frequency_hz"].items():
            assert value == pytest.approx(mb["frequency_hz"][key], rel=rtol), key


@pytest.mark.parametrize("batch_size", [1, 7, 64, 1000])
def test_batch_size_does_not_change_the_result(coarse, reference_result, batch_size: int) -> None:
    assert_same_study(run_study(coarse, POINT, batch_size=batch_size), reference_result)


@pytest.mark.parametrize("batch_size", [7, 1000])
def test_worker_processes_do_not_change_the_result(coarse, reference_result, batch_size: int) -> None:
    assert_same_study(run_study(coarse, POINT, batch_size=batch_size, workers=2), reference_result)


def test_same_seed_same_result_and_different_seeds_differ(coarse, reference_result) -> None:
    again = run_study(coarse, POINT)
    assert again.to_dict() == reference_result.to_dict()
    np.testing.assert_array_equal(again.frequency_hz, reference_result.frequency_hz)
    other = run_study(coarse, StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=1000, seed=13))
    assert other.to_dict() != reference_result.to_dict()
    assert not np.allclose(other.frequency_hz, reference_result.frequency_hz)
    assert 0 < reference_result.unstable < reference_result.samples  # a point where the seed matters


def test_a_prefix_of_a_study_is_the_smaller_study(coarse, reference_result) -> None:
    short = run_study(coarse, StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=300, seed=12))
    np.testing.assert_array_equal(short.unstable_mask, reference_result.unstable_mask[:300])
    np.testing.assert_allclose(short.frequency_hz, reference_result.frequency_hz[:300], rtol=1e-12)


def test_sample_ranges_in_any_order_summarise_to_the_study(coarse, reference_result) -> None:
    cuts = [0, 1, 255, 256, 257, 600, 999, 1000]
    parts = [sample_range(coarse, POINT, a, b) for a, b in itertools.pairwise(cuts)]
    assert_same_study(summarise(parts[::-1]), reference_result)


def test_study_result_contract(reference_result) -> None:
    d = reference_result.to_dict()
    assert list(d) == ["samples", "unstable", "unstable_fraction", "ci95", "modes"]
    assert d["samples"] == 1000
    assert d["unstable_fraction"] == d["unstable"] / 1000
    assert list(d["ci95"]) == list(wilson_interval(d["unstable"], 1000))
    assert len(d["modes"]) == 3
    freq = reference_result.frequency_hz
    for m, stats in enumerate(d["modes"]):
        s = stats["frequency_hz"]
        assert list(s) == ["min", "max", "mean", "p05", "p50", "p95"]
        assert s["min"] == freq[:, m].min() and s["max"] == freq[:, m].max()
        assert s["mean"] == pytest.approx(freq[:, m].mean(), rel=1e-14)
        assert s["p50"] == pytest.approx(np.median(freq[:, m]), rel=1e-14)
        assert s["min"] <= s["p05"] <= s["p50"] <= s["p95"] <= s["max"]
    assert np.all(np.diff(freq, axis=1) >= 0)
    assert reference_result.unstable == int(reference_result.unstable_mask.sum())


def test_histogram_on_request(coarse) -> None:
    point = StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=2e-3, n_samples=50, seed=1)
    r = run_study(coarse, point, histogram_bins=7)
    for m in r.to_dict()["modes"]:
        h = m["frequency_hz"]["histogram"]
        assert len(h["edges"]) == 8 and sum(h["counts"]) == 50
    assert "histogram" not in run_study(coarse, point).to_dict()["modes"][0]["frequency_hz"]


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_counts_increase_to_n(coarse, workers: int) -> None:
    calls: list[tuple[int, int]] = []
    point = StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1e-3, n_samples=95, seed=2)
    run_study(coarse, point, batch_size=10, workers=workers, progress=lambda d, t: calls.append((d, t)))
    done = [d for d, _ in calls]
    assert all(t == 95 for _, t in calls)
    assert done == sorted(done) and len(set(done)) == len(done) and done[-1] == 95
    if workers == 1:
        assert done == [10, 20, 30, 40, 50, 60, 70, 80, 90, 95]


@pytest.mark.parametrize("workers", [1, 2])
def test_cancellation_stops_the_study(coarse, workers: int) -> None:
    polls = []

    def cancelled() -> bool:
        polls.append(1)
        return len(polls) >= 2

    point = StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1e-3, n_samples=100_000, seed=2)
    with pytest.raises(CancelledError, match="cancelled after"):
        run_study(coarse, point, batch_size=50, workers=workers, cancelled=cancelled)
    assert len(polls) == 2


def test_cancelled_before_start(coarse) -> None:
    with pytest.raises(CancelledError, match="0 of 10"):
        run_study(coarse, StudyPoint(mu=0.3, sigma_pa=1e8, patch_m=1e-3, n_samples=10, seed=0), cancelled=lambda: True)


def test_wilson_interval_known_values() -> None:
    # Wilson (1927) score interval, z = 1.96: standard textbook values
    lo, hi = wilson_interval(5, 10)
    assert (round(lo, 4), round(hi, 4)) == (0.2366, 0.7634)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0 and hi == pytest.approx(1.959963984540054**2 / (10 + 1.959963984540054**2), rel=1e-12)
    lo, hi = wilson_interval(10, 10)
    assert hi == pytest.approx(1.0, abs=1e-12) and lo == pytest.approx(10 / (10 + 1.959963984540054**2), rel=1e-12)
    lo, hi = wilson_interval(300, 1000)
    assert (round(lo, 4), round(hi, 4)) == (0.2724, 0.3291)
    lo, hi = wilson_interval(81, 263)
    assert (round(lo, 4), round(hi, 4)) == (0.2553, 0.3662)
    with pytest.raises(InvalidParameterError, match="trials"):
        wilson_interval(0, 0)


@pytest.mark.parametrize(("k", "n"), [(0, 1), (1, 1), (3, 7), (0, 1000), (1, 1000), (500, 1000), (999, 1000), (17, 40)])
def test_wilson_interval_matches_scipy(k: int, n: int) -> None:
    ci = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(ci.low, abs=1e-9) and hi == pytest.approx(ci.high, abs=1e-9)


def test_wilson_interval_covers_at_about_95_percent() -> None:
    rng = np.random.default_rng(0)
    p, n = 0.3, 200
    hits = 0
    for k in rng.binomial(n, p, size=4000):
        lo, hi = wilson_interval(int(k), n)
        hits += lo <= p <= hi
    assert 0.93 < hits / 4000 < 0.97


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"mu": -0.1}, "mu"),
        ({"mu": math.nan}, "mu"),
        ({"mu": True}, "mu"),
        ({"sigma_pa": -1.0}, "sigma_pa"),
        ({"sigma_pa": 2e9}, "sigma_pa"),
        ({"patch_m": 0.0}, "patch_m"),
        ({"n_samples": 0}, "n_samples"),
        ({"n_samples": 10.0}, "n_samples"),
        ({"n_samples": True}, "n_samples"),
        ({"seed": -1}, "seed"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_invalid_study_points(coarse, changes: dict, name: str) -> None:
    values = {"mu": 0.3, "sigma_pa": 1e8, "patch_m": 1e-3, "n_samples": 10, "seed": 0, **changes}
    with pytest.raises(InvalidParameterError, match=name):
        run_study(coarse, StudyPoint(**values))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"batch_size": 0}, "batch_size"),
        ({"batch_size": 2.5}, "batch_size"),
        ({"workers": 0}, "workers"),
        ({"workers": True}, "workers"),
        ({"tolerance": -1.0}, "tolerance"),
    ],
)
def test_invalid_study_options(coarse, kwargs: dict, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name):
        run_study(coarse, StudyPoint(mu=0.3, sigma_pa=1e8, patch_m=1e-3, n_samples=10, seed=0), **kwargs)


@pytest.mark.parametrize(("threads", "batch_size"), [(1, 1000), (2, 1000), (2, 100), (3, 7)])
def test_threads_give_bit_identical_results(coarse, threads: int, batch_size: int) -> None:
    """Spec section 6: the split of the samples between threads does not change a single bit."""
    point = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=1100, seed=12)
    serial = run_study(coarse, point, threads=1, batch_size=1100)
    threaded = run_study(coarse, point, threads=threads, batch_size=batch_size)
    np.testing.assert_array_equal(threaded.unstable_mask, serial.unstable_mask)
    np.testing.assert_array_equal(threaded.frequency_hz, serial.frequency_hz)
    np.testing.assert_array_equal(threaded.growth_rate_per_s, serial.growth_rate_per_s)


def test_threads_report_progress_in_order_and_can_be_cancelled(coarse) -> None:
    point = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=2000, seed=12)
    calls: list[tuple[int, int]] = []
    run_study(coarse, point, threads=2, progress=lambda done, total: calls.append((done, total)))
    assert [t for _, t in calls] == [2000] * len(calls) and calls[-1][0] == 2000
    assert [d for d, _ in calls] == sorted(d for d, _ in calls)
    with pytest.raises(CancelledError):
        run_study(coarse, point, threads=2, cancelled=lambda: True)


def test_threads_must_be_a_positive_whole_number(coarse) -> None:
    with pytest.raises(InvalidParameterError, match="threads"):
        run_study(coarse, POINT, threads=0)


def test_run_studies_gives_each_point_its_run_study_result_bit_for_bit(coarse) -> None:
    """Shared random numbers and column stiffnesses change nothing (common random numbers, spec section 6)."""
    from squeal_model.montecarlo import run_studies

    points = [
        StudyPoint(mu=mu, sigma_pa=sigma, patch_m=patch, n_samples=n, seed=seed)
        for mu in (0.6, 0.3)
        for sigma in (1000e6, 50e6)
        for patch, n, seed in ((1.5e-3, 300, 12), (1.5e-3, 300, 13), (1e-6, 300, 12), (0.4e-3, 600, 12))
    ]
    points.append(StudyPoint(mu=0.3, sigma_pa=300e6, kernel="exponential", correlation_m=1e-3, n_samples=20, seed=4))
    calls: list[tuple[int, int]] = []
    results = run_studies(coarse, points, progress=lambda done, total: calls.append((done, total)))
    assert calls[-1] == (len(points), len(points)) and len(calls) == len(points)
    for point, result in zip(points, results, strict=True):
        alone = run_study(coarse, point)
        assert result.to_dict() == alone.to_dict(), point
        np.testing.assert_array_equal(result.unstable_mask, alone.unstable_mask)
        np.testing.assert_array_equal(result.frequency_hz, alone.frequency_hz)
        np.testing.assert_array_equal(result.growth_rate_per_s, alone.growth_rate_per_s)


def test_frequency_statistics_of_all_modes_at_once_are_those_of_each_mode() -> None:
    from squeal_model.results import FrequencyStats

    values = np.random.default_rng(3).random((1001, 3)) * 1e4
    assert FrequencyStats.of_modes(values, 12) == tuple(FrequencyStats.of(values[:, m], 12) for m in range(3))


@pytest.mark.parametrize(("count", "n", "minimum"), [(2, 1000, 128), (2, 200, 128), (3, 7, 1), (2, 1, 1), (4, 4, 1)])
def test_study_threads_cover_every_item_once_and_start_on_the_calling_thread(count: int, n: int, minimum: int) -> None:
    import threading

    from squeal_model._threads import study_threads

    calls: list[tuple[int, int, str]] = []
    with study_threads(count) as threads:
        assert threads is not None
        threads.map(lambda a, b: calls.append((a, b, threading.current_thread().name)), n, minimum=minimum)
    covered = sorted(i for a, b, _ in calls for i in range(a, b))
    assert covered == list(range(n))
    assert len(calls) == max(1, min(count, n // minimum))
    first = min(calls)
    assert first[0] == 0 and first[2] == threading.current_thread().name


def test_one_study_thread_is_none() -> None:
    from squeal_model._threads import study_threads

    with study_threads(1) as threads:
        assert threads is None
