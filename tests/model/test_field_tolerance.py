"""``field_tolerance`` (spec section 11, amendment of 2026-12-18): a bounded covariance error for speed.

The bound the sampler reports must hold (its linear map's covariance against ``rho``, and the
sample covariance of many draws), tolerance 0 must be today's exact sampler bit for bit, a
tolerant sampler is reproducible from its seed, and bad tolerances are rejected by name.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

import squeal_model as sm
from squeal_model import InvalidParameterError, ModelParams, make_params
from squeal_model.correlated import KERNELS, CorrelatedSampler, correlation
from squeal_model.field_source import CorrelatedField

from .test_correlated import _implied_covariance, _target_covariance

LENGTHS_M = tuple(10.0**e for e in np.arange(-6.0, 3.5, 0.5))  # 1 um ... 1 km
BAD = (-1e-3, 1.0, 1.5, math.inf, -math.inf, math.nan)


@pytest.mark.parametrize("tolerance", (1e-3, 3e-2))
@pytest.mark.parametrize("kernel", KERNELS)
def test_bound_holds_for_every_length_on_a_coarse_grid(kernel: str, tolerance: float) -> None:
    """The sampler's linear map gives every covariance entry within the reported bound, itself within the tolerance."""
    params = make_params("paper", {"nx": 24, "nz": 16})
    methods = set()
    for length in LENGTHS_M:
        sampler = CorrelatedSampler(params, 100e6, kernel, length, field_tolerance=tolerance)
        e = sampler.embedding
        methods.add(e.method)
        assert e.field_tolerance == tolerance
        assert e.covariance_error <= tolerance, (length, e)
        error = np.abs(_implied_covariance(sampler) - _target_covariance(params, kernel, length)).max()
        assert error <= e.covariance_error * (1 + 1e-9) + 1e-12, (length, e, error)
    assert {"independent", "circulant"} <= methods
    if kernel == "squared-exponential":
        assert "kronecker" in methods
    else:  # the coarse grid's cut-off grids are small: the split (a short and a long field) only at 3e-2
        assert ("cutoff-circulant" if tolerance == 1e-3 else "split-circulant") in methods


@pytest.mark.parametrize(
    ("kernel", "length"),
    [
        ("exponential", 1e-4),  # a periodic grid smaller than the exact one (lags wrap around)
        ("exponential", 1e-3),
        ("exponential", 3e-3),
        ("squared-exponential", 3e-4),  # fewer frequencies
        ("squared-exponential", 3e-3),
        ("exponential", 1.0),  # cut-off embedding without most of its frequencies
        ("exponential", 1e3),
    ],
)
def test_bound_holds_at_every_lag_of_the_paper_grid(paper: ModelParams, kernel: str, length: float) -> None:
    """300 x 200 cells: the drawn periodic field's covariance at every lag between two cells is within the bound."""
    sampler = CorrelatedSampler(paper, 500e6, kernel, length, field_tolerance=1e-3)
    e = sampler.embedding
    assert e.method in ("circulant", "cutoff-circulant", "split-circulant") and e.covariance_error <= 1e-3, e
    exact = CorrelatedSampler(paper, 500e6, kernel, length).embedding
    assert e.numbers_per_sample < exact.numbers_per_sample  # the tolerance buys fewer normals
    i, j = np.arange(paper.nz)[:, None], np.arange(-(paper.nx - 1), paper.nx)[None, :]
    target = correlation(kernel, np.hypot(i * paper.dz_m, j * paper.dx_m), length)
    error = np.abs(_lag_covariance_of(sampler._plan, paper) - target).max()
    assert error <= e.covariance_error * (1 + 1e-9) + 1e-13, (error, e)


def _lag_covariance_of(plan: object, params: ModelParams) -> np.ndarray:
    """Covariance of a circulant (or split) plan's field at every lag ``(i, j)``, ``0 <= i < nz``, ``|j| < nx``.

    Computed here from the plan's weights alone (``Re ifft2`` of the kept ``lambda`` on each periodic grid, plus
    the shift), independently of the sampler's own measurement.
    """
    from squeal_model.correlated import _Circulant, _Split

    if isinstance(plan, _Split):
        return _lag_covariance_of(plan.short, params) + _lag_covariance_of(plan.long, params)
    assert isinstance(plan, _Circulant)
    mz, mx = plan.shape
    power = np.zeros((mz, mx))
    power[plan.rows, plan.cols] = plan.scale.astype(float) ** 2
    cov = np.fft.ifft2(power).real * (mz * mx) + plan.shift
    i, j = np.arange(params.nz)[:, None], np.arange(-(params.nx - 1), params.nx)[None, :]
    return np.asarray(cov[i, j % mx])


@pytest.mark.parametrize("length", (3e-3, 1e-2, 3e-2, 0.1, 0.3))
def test_split_embedding_bound_holds_at_every_lag(paper: ModelParams, length: float) -> None:
    """The exponential at 3-100 mm: a short-range and a smooth long-range part, far fewer normals than any single
    periodic grid (at least 2 (n - 1) per axis: 240 000 a sample); the two parts' covariance at every lag between
    two cells within the bound, which is the measured error plus the single-precision share."""
    from squeal_model.correlated import _lag_covariance, _Split, _split_rounding

    sampler = CorrelatedSampler(paper, 500e6, "exponential", length, field_tolerance=1e-3)
    e, plan = sampler.embedding, sampler._plan
    assert e.method == "split-circulant" and isinstance(plan, _Split), e
    assert e.numbers_per_sample == plan.numbers_per_unit // 2 < 80_000, e
    assert 0 < e.covariance_error <= 1e-3 and e.field_tolerance == 1e-3
    assert plan.long.layout == "matmul" and plan.short.shape[0] * plan.short.shape[1] < 80_000
    # the long part's rows of the spectrum come in pairs {kz, -kz} (the real products of its DFT need both),
    # its least weighted pairs of rows dropped whole: far fewer rows than its grid's
    mz = plan.long.shape[0]
    assert set(plan.long.kz.tolist()) == set(((-plan.long.kz) % mz).tolist())
    assert plan.long.kz.size < 0.2 * mz
    i, j = np.arange(paper.nz)[:, None], np.arange(-(paper.nx - 1), paper.nx)[None, :]
    target = correlation("exponential", np.hypot(i * paper.dz_m, j * paper.dx_m), length)
    independent = _lag_covariance_of(plan, paper)
    error = np.abs(independent - target).max()
    # the sampler's own measurement (only the spectrum's kept rows, only the needed lags) is the same covariance
    measured = _lag_covariance(plan.short, paper.nz, paper.nx) + _lag_covariance(plan.long, paper.nz, paper.nx)
    np.testing.assert_allclose(measured, independent, rtol=0, atol=1e-12)
    rounding = _split_rounding(plan)
    assert error + rounding <= e.covariance_error * (1 + 1e-9), (error, rounding, e)
    assert error > 0.3 * (e.covariance_error - rounding)  # the budget is used, not wasted


def test_split_is_used_from_3_mm_to_25_pad_diagonals(paper: ModelParams) -> None:
    """The exponential with 1e-3: the split from 3 mm to 0.9 m (25 times the pad's diagonal), the plain circulant
    below (1 mm: no cheaper), the cut-off embedding above (1 m: nearly every frequency dropped, cheaper there)."""
    methods = {
        length: CorrelatedSampler(paper, 500e6, "exponential", length, field_tolerance=1e-3).embedding.method
        for length in (1e-3, 3e-3, 0.18, 0.7, 1.0)
    }
    assert methods == {
        1e-3: "circulant",
        3e-3: "split-circulant",
        0.18: "split-circulant",
        0.7: "split-circulant",
        1.0: "cutoff-circulant",
    }


def test_split_parts_are_the_exponential_and_mixtures_of_squared_exponentials() -> None:
    """``short + long = exp(-r / l)``; ``short`` is the integral of the narrow squared exponentials, ``erf(b)`` at 0."""
    from scipy.integrate import quad
    from scipy.special import erf

    from squeal_model.correlated import _exponential_split

    length, width = 1e-2, 1e-3
    short, long = _exponential_split(length, width)
    r = np.linspace(0.0, 0.05, 2001)
    np.testing.assert_allclose(short(r) + long(r), np.exp(-r / length), rtol=0, atol=2e-16)
    assert float(short(np.array(0.0))) == pytest.approx(float(erf(width / (2 * length))), rel=1e-14)
    assert np.all(np.diff(short(r)) <= 0) and np.all(short(r) >= 0)
    assert np.all(np.diff(long(r)) <= 1e-16) and np.all(long(r) > 0)

    def weight(u: float, x: float) -> float:  # t = 1 / u^2 over u in (0, width]: the components narrower than width
        t = 1.0 / (u * u)
        density = t**-1.5 * math.exp(-1.0 / (4 * length * length * t)) / (2 * length * math.sqrt(math.pi))
        return math.exp(-t * x * x) * density * 2.0 / u**3

    for x in (0.0, 1e-4, 5e-4, 1e-3, 3e-3):
        integral = quad(weight, 0.0, width, args=(x,), limit=400, epsabs=1e-15)[0]
        assert float(short(np.array(x))) == pytest.approx(integral, rel=1e-9, abs=1e-15), x


@pytest.mark.slow
def test_split_sample_covariance_is_within_bound_and_sampling_error(paper: ModelParams) -> None:
    """2000 drawn fields of the split embedding (l = 10 mm): sample covariances at several lags within bound + 4.5 SE,
    and the real and imaginary parts of a unit (two samples) uncorrelated."""
    sampler = CorrelatedSampler(paper, 500e6, "exponential", 1e-2, field_tolerance=1e-3)
    assert sampler.embedding.method == "split-circulant"
    bound = sampler.embedding.covariance_error
    g = sampler.gaussian(21, 0, 2000)
    n = g.shape[0]
    i0, j0 = 20, 30
    for di, dj in ((0, 0), (0, 1), (1, 0), (3, 4), (0, 40), (60, 0), (150, 250)):
        target = float(correlation("exponential", np.array(math.hypot(di * paper.dz_m, dj * paper.dx_m)), 1e-2))
        estimate = float((g[:, i0, j0] * g[:, i0 + di, j0 + dj]).mean())
        se = math.sqrt((1 + target**2) / n)
        assert abs(estimate - target) <= bound + 4.5 * se, (di, dj, estimate, target, bound)
    pair = float((g[0::2, i0, j0] * g[1::2, i0, j0]).mean())
    assert abs(pair) <= 4.5 * math.sqrt(2 / n), pair


def test_split_single_precision_rounding_is_within_its_share(paper: ModelParams) -> None:
    """The split plan's fields against the same normals in double precision (exact DFT matrix): far within the
    rounding its bound reserves."""
    import dataclasses

    from squeal_model.correlated import _dft_pairs, _Split, _split_rounding

    plan = CorrelatedSampler(paper, 500e6, "exponential", 1e-2, field_tolerance=1e-3)._plan
    assert isinstance(plan, _Split)
    long = plan.long
    exact_dft, _ = _dft_pairs(long.kz, long.shape[0], paper.nz, float)
    double = _Split(
        dataclasses.replace(plan.short, single=False), dataclasses.replace(long, single=False, dft_z=exact_dft)
    )
    # the real products of the row pairs are the complex DFT along z (exp(-2 pi i kz z / mz)) of the row transforms
    noise = np.random.default_rng(9).standard_normal((2, long.numbers_per_unit))
    long_double = dataclasses.replace(long, single=False, dft_z=exact_dft)
    rows = long_double._row_transforms(noise.copy())
    phase = np.exp((-2j * math.pi / long.shape[0]) * (np.arange(paper.nz)[:, None] * long.kz[None, :] % long.shape[0]))
    direct = np.einsum("zk,ukx->uzx", phase, rows)
    both = long_double.transform(noise.copy())
    np.testing.assert_allclose(both[:, :, : paper.nx], direct.real, atol=1e-12, rtol=0)
    np.testing.assert_allclose(both[:, :, paper.nx :], direct.imag, atol=1e-12, rtol=0)
    noise = np.random.default_rng(8).standard_normal((2, plan.numbers_per_unit))
    diff = plan.fields(noise.copy()) - double.fields(noise.copy())
    rounding = _split_rounding(plan)
    eps = math.sqrt(1.0 + rounding) - 1.0
    assert 0 < math.sqrt(float((diff**2).mean())) <= eps / 10
    assert float(np.abs(diff).max()) <= eps


def test_kronecker_bound_holds_on_the_paper_grid(paper: ModelParams) -> None:
    """Long squared-exponential correlation: the low-rank factors' product is within the bound of rho (per axis)."""
    for length in (1e-2, 0.1, 10.0):
        sampler = CorrelatedSampler(paper, 500e6, "squared-exponential", length, field_tolerance=1e-3)
        e = sampler.embedding
        assert e.method == "kronecker" and e.covariance_error <= 1e-3, e
        plan = sampler._plan
        cz = plan.az @ plan.az.T  # type: ignore[union-attr]
        cx = plan.ax_t.T @ plan.ax_t  # type: ignore[union-attr]
        tz = correlation(
            "squared-exponential",
            np.abs(np.subtract.outer(np.arange(paper.nz), np.arange(paper.nz))) * paper.dz_m,
            length,
        )
        tx = correlation(
            "squared-exponential",
            np.abs(np.subtract.outer(np.arange(paper.nx), np.arange(paper.nx))) * paper.dx_m,
            length,
        )
        # Cz (x) Cx - Az Az^T (x) Ax Ax^T: each entry within the factors' largest errors (summed)
        worst = np.abs(tz - cz).max() + np.abs(tx - cx).max()
        assert worst <= e.covariance_error * (1 + 1e-9), (length, worst, e)


@pytest.mark.slow
@pytest.mark.parametrize(("kernel", "length"), [("exponential", 2e-4), ("squared-exponential", 2e-3)])
def test_sample_covariance_is_within_bound_and_sampling_error(kernel: str, length: float) -> None:
    """4000 drawn fields with a large tolerance (0.05): sample covariances at several lags within bound + 4.5 SE."""
    params = make_params("paper", {"nx": 40, "nz": 30})
    sampler = CorrelatedSampler(params, 100e6, kernel, length, field_tolerance=0.05)
    bound = sampler.embedding.covariance_error
    assert 0 < bound <= 0.05
    g = sampler.gaussian(11, 0, 4000)
    n = g.shape[0]
    i0, j0 = params.nz // 3, params.nx // 3
    for di, dj in ((0, 0), (0, 1), (1, 0), (2, 3), (0, 8), (5, 0)):
        target = float(correlation(kernel, np.array(math.hypot(di * params.dz_m, dj * params.dx_m)), length))
        estimate = float((g[:, i0, j0] * g[:, i0 + di, j0 + dj]).mean())
        se = math.sqrt((1 + target**2) / n)  # standard error of a sample covariance of two standard normals
        assert abs(estimate - target) <= bound + 4.5 * se, (di, dj, estimate, target, bound)


#: sha256 (first 16 hex digits) of ``cells(7, 3, 6)`` on the paper grid, and of a 40-sample study: tolerance 0 must
#: not change a bit. Pinned before ``field_tolerance`` existed (commit af12d7a); the fields ``gaussian(7, 3, 6)``
#: (``_GAUSSIAN_BEFORE``) and the cells are still those of af12d7a but for the Kronecker method's, whose factors
#: became a pivoted Cholesky decomposition (e092179: the same law, other numbers; CHANGELOG). The cells are the
#: numpy transform of those fields bit for bit (scipy's ``ndtr``/``ndtri`` beyond ``|g| = 2``, numpy's normals).
_BEFORE = {
    ("exponential", 1e-4): "40355a6f83c09ab2",
    ("exponential", 1e-3): "03403dcf915801b4",
    ("exponential", 3e-2): "bfe6bbdfc13b2b52",
    ("squared-exponential", 1e-3): "b47f26e10bd55f70",
    ("squared-exponential", 3e-2): "51d1bce656d4ef97",  # Kronecker: pivoted Cholesky factors since e092179
    ("exponential", 1e-6): "107e48fb0bff8f48",
}
_GAUSSIAN_BEFORE = {
    ("exponential", 1e-4): "45839884d0806752",
    ("exponential", 1e-3): "96a6ba3474427979",
    ("exponential", 3e-2): "8c49e9352e9b73b0",
    ("squared-exponential", 1e-3): "3ba0136c67b5f2c0",
    ("squared-exponential", 3e-2): "f426b695c9bc8f18",  # Kronecker factors by pivoted Cholesky since (CHANGELOG)
    ("exponential", 1e-6): "7b72edcd65c4b4f1",
}
_BEFORE_STUDY = "cf3a261ae2527e1d"


def _digest(*arrays: np.ndarray) -> str:
    return hashlib.sha256(b"".join(a.tobytes() for a in arrays)).hexdigest()[:16]


@pytest.mark.parametrize(("kernel", "length"), list(_BEFORE))
def test_tolerance_zero_is_the_exact_sampler_bit_for_bit(paper: ModelParams, kernel: str, length: float) -> None:
    for kwargs in ({}, {"field_tolerance": 0.0}, {"field_tolerance": 0}):
        sampler = CorrelatedSampler(paper, 500e6, kernel, length, threads=1, **kwargs)
        assert _digest(sampler.cells(7, 3, 6)) == _BEFORE[(kernel, length)]
        assert sampler.embedding.field_tolerance == 0.0 and sampler.embedding.covariance_error <= 1e-9
    g = sampler.gaussian(7, 3, 6)
    assert _digest(g) == _GAUSSIAN_BEFORE[(kernel, length)]
    if sampler.embedding.method != "independent":  # the cells: the numpy transform of those fields, bit for bit
        from squeal_model.correlated import _truncated_unit_numpy

        reference = 500e6 * _truncated_unit_numpy(g.copy()) + paper.young_modulus_pa
        np.testing.assert_array_equal(sampler.cells(7, 3, 6), reference)


def test_tolerance_zero_study_is_unchanged(paper: ModelParams) -> None:
    point = sm.StudyPoint(
        mu=0.3, sigma_pa=500e6, kernel="exponential", correlation_m=1e-3, n_samples=40, seed=3, field_tolerance=0.0
    )
    r = sm.run_study(paper, point)
    assert _digest(r.unstable_mask, r.frequency_hz, r.growth_rate_per_s) == _BEFORE_STUDY
    assert r.field_tolerance is None and "field_tolerance" not in r.to_dict()


@pytest.mark.parametrize(
    ("kernel", "length"),
    [("exponential", 1e-3), ("squared-exponential", 0.1), ("exponential", 1.0), ("exponential", 1e-2)],
)
def test_tolerant_fields_are_reproducible_from_the_seed(paper: ModelParams, kernel: str, length: float) -> None:
    """Same seed, same fields: whatever the threads or the ranges; another seed, other fields."""
    one = CorrelatedSampler(paper, 500e6, kernel, length, threads=1, field_tolerance=1e-3)
    two = CorrelatedSampler(paper, 500e6, kernel, length, threads=2, field_tolerance=1e-3)
    whole = one.cells(5, 0, 6)
    np.testing.assert_array_equal(two.cells(5, 0, 6), whole)
    np.testing.assert_array_equal(np.concatenate([one.cells(5, 0, 3), one.cells(5, 3, 6)]), whole)
    np.testing.assert_array_equal(two.columns(5, 1, 4), one.columns(5, 1, 4))
    assert not np.array_equal(one.cells(6, 0, 6), whole)
    field = CorrelatedField(500e6, kernel, length, seed=5, sample=4, field_tolerance=1e-3)
    np.testing.assert_array_equal(field.modulus(paper), whole[4])


def test_study_names_tolerance_and_bound(paper: ModelParams) -> None:
    point = sm.StudyPoint(
        mu=0.3, sigma_pa=500e6, kernel="exponential", correlation_m=1.0, n_samples=24, seed=2, field_tolerance=1e-3
    )
    r = sm.run_study(paper, point, batch_size=8)
    bound = CorrelatedSampler(paper, 500e6, "exponential", 1.0, field_tolerance=1e-3).embedding.covariance_error
    assert r.field_tolerance == 1e-3 and r.covariance_error_bound == bound <= 1e-3
    d = r.to_dict()
    assert d["field_tolerance"] == 1e-3 and d["covariance_error_bound"] == bound
    again = sm.run_study(paper, point, batch_size=5, threads=1)
    np.testing.assert_array_equal(again.frequency_hz, r.frequency_hz)
    assert again.to_dict() == d
    assert point.covariance_error_bound(paper) == bound
    # the study's samples are the field source's fields
    cells = sm.montecarlo.sample_cells(paper, point, 0, 3)
    np.testing.assert_array_equal(
        cells, CorrelatedField(500e6, "exponential", 1.0, seed=2, field_tolerance=1e-3).cells(paper, 0, 3)
    )


@pytest.mark.parametrize("value", BAD)
def test_bad_tolerances_are_rejected_by_name(small: ModelParams, value: float) -> None:
    with pytest.raises(InvalidParameterError, match="field_tolerance") as info:
        CorrelatedSampler(small, 100e6, "exponential", 1e-3, field_tolerance=value)
    assert "below 1" in str(info.value) and "at least 0" in str(info.value)
    point = sm.StudyPoint(
        mu=0.3, sigma_pa=1e8, kernel="exponential", correlation_m=1e-3, n_samples=4, seed=0, field_tolerance=value
    )
    with pytest.raises(InvalidParameterError, match="field_tolerance"):
        sm.run_study(small, point)
    with pytest.raises(InvalidParameterError, match="field_tolerance"):
        CorrelatedField(1e8, "exponential", 1e-3, field_tolerance=value).modulus(small)


@pytest.mark.parametrize("value", ["0.1", None, True])
def test_non_numbers_are_rejected(small: ModelParams, value: object) -> None:
    with pytest.raises(InvalidParameterError, match="field_tolerance: must be a number"):
        CorrelatedSampler(small, 100e6, "exponential", 1e-3, field_tolerance=value)  # type: ignore[arg-type]


def test_patch_fields_take_no_tolerance(small: ModelParams) -> None:
    point = sm.StudyPoint(mu=0.3, sigma_pa=1e8, patch_m=1e-3, n_samples=4, seed=0, field_tolerance=1e-3)
    with pytest.raises(InvalidParameterError, match="field_tolerance: applies to correlated fields only"):
        point.validate(small)


# -- command line --
_STUDY = ["study", "--mu", "0.3", "--sigma-mpa", "500", "--kernel", "exponential", "--correlation-mm", "1000"]
_STUDY += ["--samples", "16", "--seed", "1", "--no-progress"]


@pytest.mark.parametrize("value", ["-0.001", "1", "1.5", "nan", "inf", "-inf", "x"])
def test_cli_rejects_bad_tolerances(capsys: pytest.CaptureFixture[str], value: str) -> None:
    from squeal_model.cli import main

    assert main([*_STUDY, "--field-tolerance", value]) == 2
    err = capsys.readouterr().err
    assert "argument --field-tolerance" in err and "Traceback" not in err


def test_cli_tolerance_needs_a_correlated_field(capsys: pytest.CaptureFixture[str]) -> None:
    from squeal_model.cli import main

    assert main(["analyse", "--field-tolerance", "1e-3"]) == 2
    assert "--field-tolerance applies to correlated fields" in capsys.readouterr().err
    patch = ["study", "--mu", "0.3", "--sigma-mpa", "500", "--patch-mm", "1", "--samples", "4", "--seed", "1"]
    assert main([*patch, "--field-tolerance", "1e-3"]) == 2
    assert "--field-tolerance" in capsys.readouterr().err


def test_cli_json_names_tolerance_and_bound(capsys: pytest.CaptureFixture[str], paper: ModelParams) -> None:
    import json

    from squeal_model.cli import main

    bound = CorrelatedSampler(paper, 500e6, "exponential", 1.0, field_tolerance=1e-3).embedding.covariance_error
    assert main([*_STUDY, "--field-tolerance", "1e-3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["field_tolerance"] == 1e-3 and d["covariance_error_bound"] == bound
    field = ["--sigma-mpa", "500", "--kernel", "exponential", "--correlation-mm", "1000", "--seed", "1"]
    assert main(["analyse", *field, "--field-tolerance", "1e-3", "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert a["field_tolerance"] == 1e-3 and a["covariance_error_bound"] == bound
    assert main(["analyse", *field, "--json"]) == 0  # exact: no such keys
    assert "field_tolerance" not in json.loads(capsys.readouterr().out)
    sweep = ["sweep", "--mu-start", "0.2", "--mu-stop", "0.3", "--mu-step", "0.05", *field]
    assert main([*sweep, "--field-tolerance", "1e-3", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["field_tolerance"] == 1e-3 and s["covariance_error_bound"] == bound and len(s["points"]) == 3
    assert main([*_STUDY, "--field-tolerance", "1e-3"]) == 0
    assert "field tolerance 0.001: every covariance entry" in capsys.readouterr().out


def test_processes_give_the_same_tolerant_result(small: ModelParams) -> None:
    point = sm.StudyPoint(
        mu=0.3,
        sigma_pa=1e8,
        kernel="squared-exponential",
        correlation_m=3e-4,
        n_samples=30,
        seed=4,
        field_tolerance=1e-2,
    )
    one = sm.run_study(small, point)
    two = sm.run_study(small, point, workers=2, batch_size=7)
    assert two.to_dict() == one.to_dict() and one.covariance_error_bound is not None
    np.testing.assert_array_equal(two.frequency_hz, one.frequency_hz)


@pytest.mark.parametrize("tolerance", (1e-300, 1e-12))
def test_tiny_tolerances_stay_within_their_bound_or_are_exact(tolerance: float) -> None:
    params = make_params("paper", {"nx": 24, "nz": 16})
    for kernel in KERNELS:
        for length in (1e-5, 1e-4, 1e-3, 1e-2, 1.0, 1e3):
            e = CorrelatedSampler(params, 1e8, kernel, length, field_tolerance=tolerance).embedding
            assert e.covariance_error <= max(tolerance, 1e-9), (kernel, length, e)


@pytest.mark.parametrize(
    ("kernel", "length", "layout"),
    [
        ("exponential", 1e-4, "dense"),
        ("squared-exponential", 3e-4, "scatter"),
        ("squared-exponential", 1e-3, "rows"),
        ("exponential", 1.0, "dft"),
    ],
)
def test_single_precision_rounding_is_within_its_share(
    paper: ModelParams, kernel: str, length: float, layout: str
) -> None:
    """Tolerant circulant plans transform in single precision: the fields of the same normals in double precision
    differ by far less than the rounding the bound reserves for it (and the bound includes that share)."""
    import dataclasses

    from squeal_model.correlated import _Circulant, _single_rounding

    sampler = CorrelatedSampler(paper, 500e6, kernel, length, field_tolerance=1e-3)
    plan = sampler._plan
    assert isinstance(plan, _Circulant) and plan.single and plan.layout == layout
    rounding = _single_rounding(plan)
    assert rounding <= sampler.embedding.covariance_error <= 1e-3
    double = dataclasses.replace(plan, single=False, layout="rows" if layout == "dft" else layout, dft_z=None)
    noise = np.random.default_rng(5).standard_normal((3, plan.numbers_per_unit))
    diff = plan.fields(noise.copy()) - double.fields(noise.copy())
    eps = math.sqrt(1.0 + rounding) - 1.0  # rounding = 2 eps + eps^2
    assert 0 < math.sqrt(float((diff**2).mean())) <= eps / 10
    assert float(np.abs(diff).max()) <= eps


def test_exact_plans_stay_in_double_precision(paper: ModelParams) -> None:
    """Tolerance 0: no single-precision transform (the bound stays round-off, at most 1e-9)."""
    from squeal_model.correlated import _Circulant

    for kernel, length in (("exponential", 1e-4), ("exponential", 1.0), ("squared-exponential", 1e-3)):
        plan = CorrelatedSampler(paper, 500e6, kernel, length)._plan
        assert isinstance(plan, _Circulant) and not plan.single and plan.dft_z is None
