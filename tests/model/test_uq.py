"""Uncertainty propagation (spec section 16): the exact checks, the per-sample solver, seeds, bad specs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

pytest.importorskip("openturns")
pytest.importorskip("SALib")

from squeal_model import (
    InvalidParameterError,
    ModelParams,
    StudyPoint,
    complex_modes_batch,
    make_params,
    mu_grid,
    sample_range,
    solve_equilibrium_batch,
    sweep,
)
from squeal_model.montecarlo import run_transient_study
from squeal_model.uq import UQModel, parse_spec, run_uq

MU_UNIFORM = {"dist": "uniform", "low": 0.2, "high": 0.4}


@pytest.fixture(scope="module")
def window(paper: ModelParams) -> tuple[float, float]:
    """The lock-in window of the homogeneous ``paper`` pad, from the project's own sweep (edges to 1e-4)."""
    (w,) = sweep(paper, mu_grid(0.2, 0.4, 0.005), precision=1e-4).lock_in
    return w.mu_start, w.mu_end


def share_range(window: tuple[float, float]) -> tuple[float, float]:
    """Where the exact window share of U[0.2, 0.4] lies: the edges are the first and last unstable 1e-4 multiples."""
    a, b = window
    return (b - a) / 0.2, (b - a + 2e-4) / 0.2


def overlaps(interval: tuple[float, float] | list[float], lo: float, hi: float) -> bool:
    return interval[0] <= hi and interval[1] >= lo


def test_window_share_is_about_0_103(window: tuple[float, float]) -> None:
    lo, hi = share_range(window)
    assert 0.100 < lo <= hi < 0.106


def test_uniform_mu_gives_the_window_share(window: tuple[float, float]) -> None:
    lo, hi = share_range(window)
    result = run_uq({"inputs": {"mu": MU_UNIFORM}}, method="mc", samples=4000, seed=1)
    assert result.model_evaluations == 4000
    assert overlaps(result.interval, lo, hi), (result.interval, lo, hi)
    assert result.interval[1] - result.interval[0] < 0.04
    # the model function itself: instability exactly on the window (a grid of the lattice)
    model = UQModel({"inputs": {"mu": MU_UNIFORM}})
    mus = np.round(np.arange(0.2, 0.4, 1e-4), 12)
    unstable = model.evaluate(mus[:, None]).unstable
    a, b = window
    assert np.array_equal(unstable, (mus >= a - 1e-12) & (mus <= b + 1e-12))


def test_qmc_gives_the_window_share(window: tuple[float, float]) -> None:
    lo, hi = share_range(window)
    result = run_uq({"inputs": {"mu": MU_UNIFORM}}, method="qmc", samples=2048, seed=2)
    assert result.samples == result.model_evaluations <= 2048
    assert overlaps(result.interval, lo, hi), (result.interval, lo, hi)
    # scrambled Sobol' points of a 1-d window: far tighter than Monte-Carlo's 0.02
    assert result.interval[1] - result.interval[0] < 0.01


def test_support_displacement_changes_nothing_and_has_zero_indices(window: tuple[float, float]) -> None:
    lo, hi = share_range(window)
    inputs = {"mu": MU_UNIFORM, "support_displacement_m": {"dist": "uniform", "low": 0.3e-3, "high": 0.7e-3}}
    spec = {"inputs": inputs, "quantity": "max_growth_rate", "threshold": 1.0}
    result = run_uq(spec, method="sobol", samples=1500, seed=4, bootstrap=200)
    d = result.to_dict()
    assert d["model_evaluations"] == 1500 * 4
    assert overlaps(d["interval"], lo, hi), (d["interval"], lo, hi)
    for kind in ("first", "total"):
        assert d[kind]["support_displacement_m"] == {"value": 0.0, "low": 0.0, "high": 0.0}
        assert d[kind]["mu"]["low"] <= 1.0 <= d[kind]["mu"]["high"] + 0.05
    assert d["total"]["mu"]["value"] > 0.9
    # per sample: the same friction gives the same modes whatever the support displacement
    model = UQModel(spec)
    mu = np.linspace(0.2, 0.4, 501)
    a = model.evaluate(np.column_stack([mu, np.full_like(mu, 0.3e-3)]))
    b = model.evaluate(np.column_stack([mu, np.full_like(mu, 0.7e-3)]))
    assert np.array_equal(a.unstable, b.unstable)
    assert np.array_equal(a.max_growth_rate, b.max_growth_rate)


@pytest.mark.slow
def test_subset_simulation_finds_the_normal_probability_of_the_window(window: tuple[float, float]) -> None:
    a, b = window
    # the exact value, with the edges' 1e-4 uncertainty (first/last unstable multiples)
    exact_lo = norm.cdf((b - 0.2) / 0.02) - norm.cdf((a - 0.2) / 0.02)
    exact_hi = norm.cdf((b + 1e-4 - 0.2) / 0.02) - norm.cdf((a - 1e-4 - 0.2) / 0.02)
    assert 1.6e-5 < exact_lo < exact_hi < 1.8e-5
    spec = {"inputs": {"mu": {"dist": "normal", "mean": 0.2, "std": 0.02}}}
    result = run_uq(spec, method="subset", samples=2000, seed=0)
    assert overlaps(result.interval, exact_lo, exact_hi), (result.interval, exact_lo, exact_hi)
    cov = result.to_dict()["cov"]
    assert 0 < cov < 0.5
    # plain Monte-Carlo needs (1 - p) / (p cov^2) samples for the same coefficient of variation
    mc_needed = (1 - exact_lo) / (exact_lo * cov**2)
    assert result.model_evaluations < mc_needed / 2


def test_per_sample_parameters_agree_with_the_study_engine(paper: ModelParams) -> None:
    inputs = {
        "mu": {"dist": "uniform", "low": 0.25, "high": 0.35},
        "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 230e3, "high": 282e3},
        "support_stiffness_2_n_per_m": {"dist": "normal", "mean": 256e3, "std": 20e3, "low": 200e3},
        "young_modulus_pa": {"dist": "triangular", "low": 2.7e9, "mode": 3.0e9, "high": 3.3e9},
        "disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
        "pad_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01},
        "chamfer_leading_m": {"dist": "uniform", "low": 0.0, "high": 2e-3},
        "pad_offset_m": {"dist": "uniform", "low": -4e-3, "high": -3e-3},
        "pad_length_m": {"dist": "uniform", "low": 0.029, "high": 0.031},
        "friction_arm_m": {"dist": "lognormal", "mean": 0.0195, "std": 0.0005},
        "disc_stiffness_n_per_m": {"dist": "uniform", "low": 2.9e9, "high": 3.1e9},
    }
    model = UQModel({"inputs": inputs})
    rng = np.random.default_rng(5)
    X = model.transform(rng.random((40, len(inputs))))
    X[::2, model.names.index("disc_damping_ratio")] = 0.0  # undamped and damped samples in one batch
    X[::2, model.names.index("pad_damping_ratio")] = 0.0
    out = model.evaluate(X)
    for i in range(X.shape[0]):
        p = model.params_of(X, i)
        mu = X[i, 0]
        k = np.full((1, p.nx), p.homogeneous_column_stiffness_n_per_m)
        eq = solve_equilibrium_batch(p, k, mu)
        modes = complex_modes_batch(p, eq.stiffness)
        assert bool(modes.system_unstable[0]) == bool(out.unstable[i])
        assert math.isclose(modes.growth_rate_per_s[0].max(), out.max_growth_rate[i], rel_tol=1e-7, abs_tol=1e-6)
    assert out.unstable.any() and not out.unstable.all()
    assert ((out.margin > 0) == out.unstable).all()


def test_a_sample_field_is_the_study_sample(paper: ModelParams) -> None:
    # mu fixed at 0.3, an input without effect: sample i's field is sample i of the study with the seed
    spec = {
        "params": {"mu": 0.3},
        "inputs": {"support_displacement_m": {"dist": "uniform", "low": 0.4e-3, "high": 0.6e-3}},
        "field": {"sigma_mpa": 300.0, "patch_mm": 1.5},
    }
    model = UQModel(spec, seed=11)
    n = 600
    X = np.full((n, 1), 0.5e-3)
    out = model.evaluate(X)
    study = sample_range(paper, StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=1.5e-3, n_samples=n, seed=11), 0, n)
    assert np.array_equal(out.unstable, study.unstable)
    assert np.array_equal(out.max_growth_rate, study.growth_rate_per_s.max(axis=1))
    # any subset of field indices, in any order, gives the same samples
    ids = np.array([599, 3, 256, 255, 0])
    again = model.evaluate(X[: ids.size], ids)
    assert np.array_equal(again.max_growth_rate, study.growth_rate_per_s.max(axis=1)[ids])


def test_reproducible_whatever_the_threads_and_workers() -> None:
    spec = {
        "inputs": {"mu": MU_UNIFORM, "young_modulus_pa": {"dist": "uniform", "low": 2.7e9, "high": 3.3e9}},
        "field": {"sigma_mpa": 300.0, "patch_mm": 5.0},
    }
    one = run_uq(spec, method="mc", samples=700, seed=9, threads=1).to_dict()
    two = run_uq(spec, method="mc", samples=700, seed=9, threads=2).to_dict()
    assert one == two
    homogeneous = {
        "inputs": {"mu": MU_UNIFORM, "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 2e5, "high": 3e5}}
    }
    w1 = run_uq(homogeneous, method="mc", samples=9000, seed=9, workers=1)
    w2 = run_uq(homogeneous, method="mc", samples=9000, seed=9, workers=2)
    assert w1.to_dict() == w2.to_dict()
    assert w1.Y is not None and w2.Y is not None and np.array_equal(w1.Y, w2.Y)
    other = run_uq(homogeneous, method="mc", samples=9000, seed=10)
    assert other.Y is not None and not np.array_equal(other.Y, w1.Y)


def test_sobol_with_a_field_counts_it_as_one_group() -> None:
    spec = {
        "inputs": {"mu": {"dist": "uniform", "low": 0.27, "high": 0.31}},
        "field": {"sigma_mpa": 300.0, "patch_mm": 5.0},
        "quantity": "max_growth_rate",
        "threshold": 1.0,
    }
    d = run_uq(spec, method="sobol", samples=256, seed=1, bootstrap=100).to_dict()
    assert set(d["first"]) == set(d["total"]) == {"mu", "field"}
    assert d["model_evaluations"] == 256 * 4
    for name in ("mu", "field"):
        assert d["total"][name]["low"] <= d["total"][name]["value"] <= d["total"][name]["high"]


def test_pce_reports_q2_and_the_surrogate_probability() -> None:
    # inside the window the growth rate is smooth: the chaos must fit it and agree with the runs
    spec = {
        "inputs": {
            "mu": {"dist": "uniform", "low": 0.289, "high": 0.298},
            "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 230e3, "high": 282e3},
        },
        "quantity": "max_growth_rate",
        "threshold": 380.0,
    }
    result = run_uq(spec, method="pce", samples=300, seed=2)
    d = result.to_dict()
    assert d["model_evaluations"] == 300
    assert 0.9 < d["q2"] <= 1.0 and d["held_out_r2"] > 0.9
    assert 0.05 < d["probability"] < 0.95
    assert d["surrogate_interval"][0] <= d["surrogate_probability"] <= d["surrogate_interval"][1]
    assert abs(d["surrogate_probability"] - d["probability"]) < 3 * math.sqrt(0.25 / 300) + 0.02
    assert result.held_out is not None and result.held_out[0].size == 60
    # across the window's edges a polynomial cannot follow the growth rate: the low Q2 says so
    edges = run_uq({"inputs": {"mu": MU_UNIFORM}}, method="pce", samples=300, seed=2).to_dict()
    assert edges["q2"] < 0.9 and edges["target"] == "max_growth_rate"


@pytest.mark.parametrize(
    ("spec", "words"),
    [
        ({"inputs": {"friction": MU_UNIFORM}}, "unknown uncertain input"),
        ({"inputs": {"mu": {"dist": "uniform", "low": 0.4, "high": 0.2}}}, "low < high"),
        ({"inputs": {"mu": {"dist": "uniform", "low": -0.1, "high": 0.2}}}, "outside the valid range"),
        ({"inputs": {"mu": {"dist": "normal", "mean": 0.3, "std": 0.0}}}, "positive std"),
        ({"inputs": {"mu": {"dist": "triangular", "low": 0.2, "mode": 0.5, "high": 0.4}}}, "low <= mode <= high"),
        ({"inputs": {"mu": {"dist": "beta", "low": 0.2, "high": 0.4}}}, "inputs.mu"),
        ({"inputs": {"mu": {"dist": "uniform", "low": 0.2, "high": 0.4, "mode": 0.3}}}, "inputs.mu"),
        ({"inputs": {"disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 1.5}}}, "outside the valid range"),
        ({"inputs": {"nx": {"dist": "uniform", "low": 100, "high": 300}}}, "whole number"),
        ({"params": {"mu": 0.3}, "inputs": {"mu": MU_UNIFORM}}, "both fixed"),
        ({"inputs": {"patch_mm": {"dist": "uniform", "low": 1.0, "high": 2.0}}}, "homogeneous"),
        ({"inputs": {"mu": MU_UNIFORM}, "field": {"sigma_mpa": 300.0}}, "patch size"),
        ({"inputs": {"mu": MU_UNIFORM}, "field": {"sigma_mpa": 1200.0, "patch_mm": 1.0}}, "E0 - 3 sigma"),
        ({"inputs": {"mu": MU_UNIFORM}, "quantity": "max_growth_rate"}, "threshold"),
        ({"inputs": {"mu": MU_UNIFORM}, "threshold": 2.0}, "no threshold"),
        ({"inputs": {"mu": MU_UNIFORM}, "preset": "nope"}, "unknown preset"),
        ({"inputs": {"mu": MU_UNIFORM}, "params": {"disc_mass_kg": -1.0}}, "disc_mass_kg"),
        ({"inputs": {"mu": MU_UNIFORM}, "extra": 1}, "extra"),
    ],
)
def test_bad_specs_are_rejected_before_any_work(spec: dict[str, object], words: str) -> None:
    with pytest.raises(InvalidParameterError, match=words):
        run_uq(spec, method="mc", samples=10, seed=0)


def test_draws_outside_the_valid_range_are_rejected() -> None:
    # E0 - 3 sigma < 0 only for some draws of sigma
    spec = {
        "inputs": {"mu": MU_UNIFORM, "sigma_mpa": {"dist": "uniform", "low": 100.0, "high": 1100.0}},
        "field": {"patch_mm": 2.0},
    }
    with pytest.raises(InvalidParameterError, match="E0 - 3 sigma"):
        run_uq(spec, method="mc", samples=200, seed=0)
    # a normal of a positive parameter that reaches below 0
    spec = {"inputs": {"pad_mass_kg": {"dist": "normal", "mean": 0.07, "std": 0.05}}}
    with pytest.raises(InvalidParameterError, match="pad_mass_kg: sample"):
        run_uq(spec, method="mc", samples=500, seed=0)


def test_checking_the_draws_takes_memory_independent_of_the_sample_count() -> None:
    """Millions of draws are checked block by block. Every parameter of every sample at once, and the
    springs of every column, needed more than a pool worker's 2 GB for 2 million samples of the 30 x 20
    pad (458 MB for one of its arrays), so a valid service job failed in its worker."""
    import tracemalloc

    model = UQModel({"params": {"nx": 30, "nz": 20}, "inputs": {"mu": MU_UNIFORM}}, seed=0)
    n = 200_000
    X = np.random.default_rng(0).uniform(0.2, 0.4, (n, 1))
    tracemalloc.start()
    try:
        model.check_draws(X)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    # one block's arrays (4096 samples x ~30 parameters and 30 columns: about 2 MB); all rows at once: > 90 MB
    assert peak < 20 * 2**20, peak
    # and the first bad draw is still named by its place among all the samples
    X[150_001, 0] = -1.0
    with pytest.raises(InvalidParameterError, match="sample 150001 draws -1"):
        model.check_draws(X)


def test_methods_and_quantities_that_cannot_run_say_so() -> None:
    with pytest.raises(InvalidParameterError, match="transient_max_ms"):
        run_uq({"inputs": {"mu": MU_UNIFORM}, "quantity": "peak_disc_velocity", "transient_max_ms": 0.0}, samples=10)
    field = {"inputs": {"mu": MU_UNIFORM}, "field": {"sigma_mpa": 300.0, "patch_mm": 5.0}}
    with pytest.raises(InvalidParameterError, match="deterministic"):
        run_uq(field, method="subset", samples=100)
    with pytest.raises(InvalidParameterError, match="method"):
        run_uq({"inputs": {"mu": MU_UNIFORM}}, method="lhs", samples=10)
    growth = {"inputs": {"mu": MU_UNIFORM}, "quantity": "max_growth_rate", "threshold": -5.0}
    with pytest.raises(InvalidParameterError, match="threshold > 0"):
        run_uq(growth, method="subset", samples=100)
    corr = {
        "inputs": {"correlation_mm": {"dist": "uniform", "low": 1e-8, "high": 1e-7}},
        "field": {"sigma_mpa": 300.0, "kernel": "exponential"},
    }
    with pytest.raises(InvalidParameterError, match="correlation_mm: the uniform distribution reaches 1e-08"):
        run_uq(corr, method="mc", samples=10)
    with pytest.raises(InvalidParameterError, match="at least one"):
        run_uq({"inputs": {}}, samples=10)


def test_spec_is_a_python_object_too() -> None:
    spec = parse_spec({"inputs": {"mu": MU_UNIFORM}})
    assert run_uq(spec, samples=50, seed=3).to_dict() == run_uq(spec.model_dump(), samples=50, seed=3).to_dict()


def test_uncertain_patch_size_draws_each_sample_with_its_own_layout(paper: ModelParams) -> None:
    spec = {
        "params": {"mu": 0.3},
        "inputs": {"patch_mm": {"dist": "uniform", "low": 1.0, "high": 6.0}},
        "field": {"sigma_mpa": 300.0},
    }
    model = UQModel(spec, seed=4)
    X = np.array([[1.5], [5.0], [1.5]])
    out = model.evaluate(X, np.array([0, 1, 2]))
    for i, patch in enumerate((1.5, 5.0, 1.5)):
        ref = sample_range(paper, StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=patch * 1e-3, n_samples=3, seed=4), 0, 3)
        assert out.max_growth_rate[i] == ref.growth_rate_per_s.max(axis=1)[i]


def test_make_params_of_a_sample_is_valid(paper: ModelParams) -> None:
    model = UQModel({"inputs": {"mu": MU_UNIFORM}})
    assert model.params_of(np.array([[0.3]]), 0) == paper
    assert make_params("paper") == paper


@pytest.mark.parametrize(
    ("name", "value", "study"),
    [
        ("sigma_mpa", 200.0, {"sigma_pa": 200e6}),
        ("young_modulus_pa", 2.8e9, {"params": {"young_modulus_pa": 2.8e9}}),
        ("pad_thickness_m", 0.011, {"params": {"pad_thickness_m": 0.011}}),
    ],
)
def test_uncertain_field_scalars_scale_the_study_field(name: str, value: float, study: dict[str, object]) -> None:
    # a sample whose sigma, E0 or t is drawn has the field the study with that value draws (the
    # truncated-normal field E0 + sigma Z is linear in E0 and sigma, its stiffness in 1/t)
    spec = {
        "params": {"mu": 0.3},
        "inputs": {name: {"dist": "uniform", "low": 0.9 * value, "high": 1.1 * value}},
        "field": {"sigma_mpa": 300.0, "patch_mm": 1.5},
    }
    model = UQModel(spec, seed=21)
    n = 300
    out = model.evaluate(np.full((n, 1), value))
    overrides = study.get("params", {})
    assert isinstance(overrides, dict)
    params = make_params("paper", overrides)
    sigma = study.get("sigma_pa", 300e6)
    assert isinstance(sigma, float)
    ref = sample_range(params, StudyPoint(mu=0.3, sigma_pa=sigma, patch_m=1.5e-3, n_samples=n, seed=21), 0, n)
    np.testing.assert_allclose(out.max_growth_rate, ref.growth_rate_per_s.max(axis=1), rtol=1e-8, atol=1e-6)
    assert (out.unstable == ref.unstable).mean() > 0.99


def test_a_correlated_sample_field_is_the_study_sample(paper: ModelParams) -> None:
    spec = {
        "params": {"mu": 0.3},
        "inputs": {"support_displacement_m": {"dist": "uniform", "low": 0.4e-3, "high": 0.6e-3}},
        "field": {"sigma_mpa": 300.0, "kernel": "squared-exponential", "correlation_mm": 3.0},
    }
    model = UQModel(spec, seed=5)
    n = 70
    out = model.evaluate(np.full((n, 1), 0.5e-3))
    point = StudyPoint(mu=0.3, sigma_pa=300e6, kernel="squared-exponential", correlation_m=3e-3, n_samples=n, seed=5)
    ref = sample_range(paper, point, 0, n)
    assert np.array_equal(out.unstable, ref.unstable)
    assert np.array_equal(out.max_growth_rate, ref.growth_rate_per_s.max(axis=1))


def test_lognormal_fields_keep_e0_and_sigma_fixed() -> None:
    spec = {
        "inputs": {"young_modulus_pa": {"dist": "uniform", "low": 2.7e9, "high": 3.3e9}},
        "field": {"sigma_mpa": 300.0, "kernel": "exponential", "correlation_mm": 2.0, "marginal": "lognormal"},
    }
    with pytest.raises(InvalidParameterError, match="lognormal"):
        UQModel(spec)


@pytest.mark.slow
def test_peak_disc_velocity_is_the_transient_of_each_sample(paper: ModelParams) -> None:
    # spec section 15's reference numbers of the homogeneous pad (perturbation 1e-9 m)
    model = UQModel({"inputs": {"mu": MU_UNIFORM}, "quantity": "peak_disc_velocity"})
    out = model.evaluate(np.array([[0.25], [0.2835], [0.3]]))
    assert out.peak_disc_velocity is not None and out.saturated is not None
    assert out.peak_disc_velocity[0] < 1e-4 and not out.unstable[0]
    assert math.isclose(out.peak_disc_velocity[1], 4.955e-4, rel_tol=0.02)
    assert math.isclose(out.peak_disc_velocity[2], 5.0e-3, rel_tol=0.05)
    assert out.saturated[1:].all()
    # with a patch field: sample i is the transient study's sample i
    spec = {
        "params": {"mu": 0.3},
        "inputs": {"disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01}},
        "field": {"sigma_mpa": 300.0, "patch_mm": 1.5},
        "quantity": "peak_disc_velocity",
        "transient_max_ms": 60.0,
    }
    n = 6
    field = UQModel(spec, seed=3).evaluate(np.zeros((n, 1)))
    point = StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=1.5e-3, n_samples=n, seed=3)
    study = run_transient_study(paper, point, max_duration_s=0.06)
    assert field.peak_disc_velocity is not None
    np.testing.assert_allclose(field.peak_disc_velocity, study.peak_velocity_m_per_s, rtol=1e-9)
    d = run_uq(spec, method="mc", samples=8, seed=3).to_dict()
    assert {"unsaturated_unstable_samples", "unstable_but_quiet_samples", "transient_max_ms"} <= set(d)


def test_each_sample_removes_the_columns_its_own_parameters_remove() -> None:
    inputs = {
        "chamfer_leading_m": {"dist": "uniform", "low": 0.0, "high": 2e-3},
        "chamfer_trailing_m": {"dist": "uniform", "low": 0.0, "high": 1e-3},
        "slot_width_m": {"dist": "uniform", "low": 0.0, "high": 2e-3},
        "slot_position_m": {"dist": "uniform", "low": -3e-3, "high": 3e-3},
        "pad_length_m": {"dist": "uniform", "low": 0.029, "high": 0.031},
    }
    model = UQModel({"inputs": inputs})
    X = model.transform(np.random.default_rng(8).random((30, 5)))
    X[:6, 4] = 0.030  # column width 0.1 mm: chamfers and slot edges exactly on column centres
    X[:6, 0] = [0.05e-3, 0.15e-3, 1.0e-3, 1.05e-3, 0.0, 2e-3]
    X[:6, 2] = [0.2e-3, 0.3e-3, 1.0e-3, 0.0, 0.1e-3, 2e-3]
    X[:6, 3] = [0.0, 0.05e-3, 0.1e-3, -1.0e-3, 0.0, 0.0]
    springs = model._springs(model.values(X))
    for i in range(X.shape[0]):
        assert np.array_equal(springs[i], model.params_of(X, i).spring_columns), i
