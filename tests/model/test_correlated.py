"""Correlated random fields (spec section 11): exact covariance, marginals, limits, streams."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from squeal_model import InvalidParameterError, ModelParams, make_params
from squeal_model.correlated import KERNELS, CorrelatedSampler, correlation

LENGTHS_M = tuple(10.0**e for e in np.arange(-6.0, 0.5, 0.5))  # 1 um ... 1 m


def _implied_covariance(sampler: CorrelatedSampler) -> np.ndarray:
    """The exact covariance of the cells' Gaussian field: the sampler's linear map applied to each basis vector."""
    plan = sampler._plan
    basis = np.eye(plan.numbers_per_unit)
    fields = plan.fields(basis)  # (units * samples_per_unit, nz, nx)
    spu = plan.samples_per_unit
    p = sampler.params
    first = fields[0::spu].reshape(-1, p.nz * p.nx)  # the first sample of each unit
    cov = first.T @ first
    if spu == 2:  # the second sample of a unit (imaginary part) must have the same law, independently
        from squeal_model.correlated import _Circulant, _single_rounding, _Split, _split_rounding

        # round-off; a tolerant plan's single-precision transforms: the rounding share of its bound
        atol = _single_rounding(plan) if isinstance(plan, _Circulant) and plan.single else 1e-9
        if isinstance(plan, _Split):
            atol = _split_rounding(plan)
        second = fields[1::spu].reshape(-1, p.nz * p.nx)
        np.testing.assert_allclose(second.T @ second, cov, atol=atol)
        np.testing.assert_allclose(first.T @ second, 0.0, atol=atol)
    return cov


def _target_covariance(params: ModelParams, kernel: str, length: float) -> np.ndarray:
    z = (np.arange(params.nz) + 0.5) * params.dz_m
    x = (np.arange(params.nx) + 0.5) * params.dx_m
    Z, X = np.meshgrid(z, x, indexing="ij")
    pts = np.stack([Z.ravel(), X.ravel()], axis=1)
    r = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2))
    return correlation(kernel, r, length)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("length", (*LENGTHS_M, 30.0, 1000.0))
def test_covariance_is_exact_for_every_length(kernel: str, length: float) -> None:
    """On a coarse grid the sampler's linear map reproduces rho between every two cells (every method)."""
    params = make_params("paper", {"nx": 12, "nz": 8})
    sampler = CorrelatedSampler(params, 100e6, kernel, length)
    cov = _implied_covariance(sampler)
    np.testing.assert_allclose(cov, _target_covariance(params, kernel, length), atol=1e-9, rtol=0)
    assert sampler.embedding.covariance_error <= 1e-9


@pytest.mark.parametrize("kernel", KERNELS)
def test_paper_grid_embedding_valid_for_every_length(paper: ModelParams, kernel: str) -> None:
    """On the 300 x 200 grid an exact method exists from 1 um to beyond the pad, and each is checked."""
    methods = set()
    for length in (*LENGTHS_M, 30.0):
        e = CorrelatedSampler(paper, 500e6, kernel, length).embedding
        methods.add(e.method)
        assert e.covariance_error <= 1e-9, (length, e)
        if e.method in ("circulant", "cutoff-circulant"):
            assert e.min_eigenvalue_ratio >= -1e-13, (length, e)
    # the minimal embedding alone is not valid for every length: the fallbacks are exercised
    expected = {"independent", "circulant", "cutoff-circulant" if kernel == "exponential" else "kronecker"}
    assert methods == expected


def test_minimal_embedding_fails_at_long_exponential_correlation(paper: ModelParams) -> None:
    """The reason for the fallback: the minimal periodic grid has negative eigenvalues for l = 30 mm."""
    from squeal_model.correlated import _circulant_plan

    def rho(r: np.ndarray) -> np.ndarray:
        return correlation("exponential", r, 0.03)

    _, ratio, _ = _circulant_plan(rho, paper.nz, paper.nx, paper.dz_m, paper.dx_m, 2 * 199, 2 * 299)
    assert ratio < -1e-4


@pytest.mark.parametrize(
    ("kernel", "length", "method"),
    [
        ("exponential", 2e-3, "circulant"),
        ("exponential", 0.05, "cutoff-circulant"),
        ("squared-exponential", 2e-3, "circulant"),
        ("squared-exponential", 0.02, "kronecker"),
    ],
)
def test_empirical_correlation_matches_rho(small: ModelParams, kernel: str, length: float, method: str) -> None:
    """Sample correlations at lags along x, along z and diagonally agree with rho within sampling error."""
    sampler = CorrelatedSampler(small, 300e6, kernel, length)
    assert sampler.embedding.method == method
    n = 4000
    g = sampler.gaussian(7, 0, n)
    assert abs(g.mean()) < 5 / math.sqrt(n)
    i0, j0 = 5, 8
    for di, dj in [(0, 1), (0, 2), (0, 5), (1, 0), (3, 0), (1, 1), (2, 3), (4, 4)]:
        a, b = g[:, i0, j0], g[:, i0 + di, j0 + dj]
        r = math.hypot(di * small.dz_m, dj * small.dx_m)
        rho = float(correlation(kernel, np.array(r), length))
        est = float(np.corrcoef(a, b)[0, 1])
        # standard error of a sample correlation: (1 - rho^2) / sqrt(n); 4.5 of them
        assert abs(est - rho) < 4.5 * (1 - rho**2) / math.sqrt(n) + 1e-3, (di, dj, est, rho)


@pytest.mark.parametrize("marginal", ["truncnormal", "lognormal"])
@pytest.mark.parametrize("length", [1e-6, 2e-3, 0.05])
def test_marginal_ks(small: ModelParams, marginal: str, length: float) -> None:
    """One cell across independent samples follows the marginal law (Kolmogorov-Smirnov)."""
    sigma, e0 = 800e6, small.young_modulus_pa
    E = CorrelatedSampler(small, sigma, "exponential", length, marginal).cells(3, 0, 3000)
    values = E[:, 2, 3]
    if marginal == "truncnormal":
        law = stats.truncnorm(-3, 3, loc=e0, scale=sigma)
        assert values.min() >= e0 - 3 * sigma and values.max() <= e0 + 3 * sigma
    else:
        s2 = math.log1p((sigma / e0) ** 2)
        law = stats.lognorm(math.sqrt(s2), scale=math.exp(math.log(e0) - s2 / 2))
        assert values.min() > 0
        assert abs(law.mean() - e0) < 1e-6 * e0 and abs(law.std() - sigma) < 1e-6 * sigma
    assert stats.kstest(values, law.cdf).pvalue > 1e-3


def test_ks_rejects_the_wrong_marginal(small: ModelParams) -> None:
    """The KS check can fail: lognormal draws are not the truncated normal."""
    sigma, e0 = 800e6, small.young_modulus_pa
    # seed 4: under the per-unit SFC64 streams seed 3 is a 1-in-1000 draw here (p = 8e-4; the p-values
    # of 400 seeds are uniform: 0.5 % below 1e-3, 4.8 % below 0.05)
    values = CorrelatedSampler(small, sigma, "exponential", 1e-6, "lognormal").cells(4, 0, 30).ravel()
    assert stats.kstest(values, stats.truncnorm(-3, 3, loc=e0, scale=sigma).cdf).pvalue < 1e-6
    law = stats.lognorm(math.sqrt(math.log1p((sigma / e0) ** 2)), scale=e0 / math.sqrt(1 + (sigma / e0) ** 2))
    assert stats.kstest(values, law.cdf).pvalue > 1e-3


def test_short_correlation_is_independent_cells(small: ModelParams) -> None:
    """l -> 0: independent cells (method and statistics), and l just above the cut agrees."""
    tiny = CorrelatedSampler(small, 500e6, "exponential", 1e-6)
    assert tiny.embedding.method == "independent"
    near = CorrelatedSampler(small, 500e6, "exponential", small.dx_m / 30)
    assert near.embedding.method == "circulant"
    for sampler in (tiny, near):
        g = sampler.gaussian(11, 0, 3000)
        for a, b in [((4, 4), (4, 5)), ((4, 4), (5, 4)), ((4, 4), (5, 5))]:
            assert abs(np.corrcoef(g[:, a[0], a[1]], g[:, b[0], b[1]])[0, 1]) < 4.5 / math.sqrt(3000)
        # column sums of independent cells: variance nz (within sampling error)
        var = g.sum(axis=1).var(axis=0).mean()
        assert abs(var / small.nz - 1) < 0.05


@pytest.mark.parametrize("kernel", KERNELS)
def test_long_correlation_is_a_homogeneous_random_pad(small: ModelParams, kernel: str) -> None:
    """Large l: each sample is (almost) one modulus over the whole pad, drawn from the marginal."""
    E = CorrelatedSampler(small, 500e6, kernel, 1000.0).cells(5, 0, 2000)
    spread = E.std(axis=(1, 2))
    # within a sample the field varies like sqrt(r / l) (exponential) or r / l: tiny at l = 1 km
    assert spread.max() < 0.02 * 500e6
    law = stats.truncnorm(-3, 3, loc=small.young_modulus_pa, scale=500e6)
    assert stats.kstest(E[:, 0, 0], law.cdf).pvalue > 1e-3


@pytest.mark.parametrize(
    ("kernel", "length"),
    [("exponential", 1e-6), ("exponential", 2e-3), ("exponential", 0.05), ("squared-exponential", 0.02)],
)
def test_streams_do_not_depend_on_chunking(small: ModelParams, kernel: str, length: float) -> None:
    """Sample i is the same whichever range computes it (odd starts split circulant pairs)."""
    sampler = CorrelatedSampler(small, 500e6, kernel, length)
    whole = sampler.columns(9, 0, 600)
    parts = np.concatenate([sampler.columns(9, a, b) for a, b in [(0, 1), (1, 101), (101, 257), (257, 600)]])
    np.testing.assert_array_equal(parts, whole)
    cells = sampler.cells(9, 255, 259)
    np.testing.assert_allclose(
        cells.sum(axis=1) * small.dx_m * small.dz_m / small.pad_thickness_m, whole[255:259], rtol=1e-12
    )
    assert not np.array_equal(sampler.columns(10, 0, 5), whole[:5])


@pytest.mark.parametrize(
    ("kernel", "length"), [("exponential", 1e-6), ("exponential", 2e-3), ("squared-exponential", 0.02)]
)
def test_consecutive_ranges_continue_the_stream(small: ModelParams, kernel: str, length: float) -> None:
    """A sampler that continues its generator across ranges (a study's chunks) gives a fresh sampler's samples."""
    whole = CorrelatedSampler(small, 500e6, kernel, length).columns(9, 0, 600)
    sampler = CorrelatedSampler(small, 500e6, kernel, length)
    ranges = [(0, 64), (64, 128), (128, 200), (200, 256), (256, 320), (330, 400), (300, 340), (40, 90), (90, 600)]
    for a, b in ranges:
        np.testing.assert_array_equal(sampler.columns(9, a, b), whole[a:b], err_msg=f"samples {a}..{b}")
    assert not np.array_equal(sampler.columns(10, 90, 95), whole[90:95])


def test_sigma_zero_is_homogeneous(small: ModelParams) -> None:
    for marginal in ("truncnormal", "lognormal"):
        E = CorrelatedSampler(small, 0.0, "exponential", 1e-3, marginal).cells(1, 0, 3)
        np.testing.assert_allclose(E, small.young_modulus_pa, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"kernel": "gaussian"}, "kernel"),
        ({"marginal": "normal"}, "marginal"),
        ({"correlation_m": -1e-3}, "correlation_m"),
        ({"correlation_m": 0.0}, "correlation_m"),
        ({"correlation_m": float("nan")}, "correlation_m"),
        ({"sigma_pa": 1100e6}, "sigma_pa"),
        ({"sigma_pa": -1.0}, "sigma_pa"),
    ],
)
def test_invalid_settings_name_the_problem(small: ModelParams, kwargs: dict[str, object], name: str) -> None:
    settings: dict[str, object] = {"sigma_pa": 500e6, "kernel": "exponential", "correlation_m": 1e-3}
    settings.update(kwargs)
    with pytest.raises(InvalidParameterError) as err:
        CorrelatedSampler(small, **settings)  # type: ignore[arg-type]
    assert err.value.name == name


def test_lognormal_allows_large_sigma(small: ModelParams) -> None:
    E = CorrelatedSampler(small, 2000e6, "exponential", 1e-3, "lognormal").cells(1, 0, 2)
    assert (E > 0).all()


def test_transform_polynomial_meets_its_bound() -> None:
    """The fast truncated-normal transform is within TRANSFORM_ERROR of ndtri(Phi_lo + span ndtr(g)) everywhere."""
    from squeal_model.correlated import TRANSFORM_ERROR, _exact_truncated_unit, truncated_unit

    # dense in the polynomial's range (spacing 2e-6), the switch at |g| = 2, the tails and saturation
    g = np.concatenate([np.linspace(-2.0, 2.0, 2_000_001), np.linspace(-40.0, 40.0, 400_001)])
    g = np.concatenate([g, np.nextafter(2.0, 0.0) * np.array([1, -1]), np.nextafter(2.0, 3.0) * np.array([1, -1])])
    fast, exact = truncated_unit(g.copy()), _exact_truncated_unit(g.copy())
    err = np.abs(fast - exact)
    assert err.max() <= TRANSFORM_ERROR, err.max()
    assert err.max() > 0  # it is an approximation: the test compares two different computations
    assert np.all(np.diff(fast[:2_000_001]) >= 0)  # monotone on the dense grid
    tails = np.abs(g) > 2.0
    np.testing.assert_array_equal(fast[tails], exact[tails])  # beyond |g| = 2: scipy's ndtr and ndtri themselves
    assert np.abs(fast).max() <= 3.0 + 1e-15  # saturates at the truncation (as the formula does)
    # in place on a contiguous array, whatever the chunk boundaries (odd length, 3-D)
    field = np.random.default_rng(0).standard_normal((3, 7, 1171))
    ref = _exact_truncated_unit(field.copy())
    out = truncated_unit(field)
    assert out is field
    np.testing.assert_allclose(out, ref, atol=TRANSFORM_ERROR, rtol=0)


def test_compiled_transform_is_the_numpy_reference_bit_for_bit() -> None:
    """The compiled pass gives bit for bit the numpy reference: its polynomial where |g| <= 2, and beyond it
    scipy's own ndtr and ndtri (called from numba), so the cells of a seed are those of the numpy path."""
    from squeal_model.correlated import _exact_truncated_unit, _truncated_unit_numpy, truncated_unit

    g = np.random.default_rng(3).standard_normal((5, 211, 307)) * 1.2  # odd sizes: block ends
    g.flat[:6] = [np.nextafter(2.0, 3.0), -np.nextafter(2.0, 3.0), 2.0, -2.0, 40.0, -40.0]  # switch, saturation
    far = np.abs(g) > 2.0
    assert 0 < far.sum() < g.size  # both pieces are exercised
    fast, reference = truncated_unit(g.copy()), _truncated_unit_numpy(g.copy())
    np.testing.assert_array_equal(fast, reference)
    np.testing.assert_array_equal(fast[far], _exact_truncated_unit(g[far]))


@pytest.mark.parametrize(
    ("kernel", "length"),
    [("exponential", 1e-6), ("exponential", 2e-3), ("exponential", 0.05), ("squared-exponential", 0.02)],
)
def test_threads_give_bit_identical_fields(small: ModelParams, kernel: str, length: float) -> None:
    """The units of a range are split between threads; the fields and columns do not depend on how many."""
    ref = CorrelatedSampler(small, 500e6, kernel, length, threads=1)
    columns, cells = ref.columns(9, 3, 300), ref.cells(9, 250, 262)
    for threads in (2, 3, 7):
        sampler = CorrelatedSampler(small, 500e6, kernel, length, threads=threads)
        np.testing.assert_array_equal(sampler.columns(9, 3, 300), columns)
        np.testing.assert_array_equal(sampler.cells(9, 250, 262), cells)


def test_each_unit_has_its_own_documented_stream(small: ModelParams) -> None:
    """Sample i of independent cells is the normals of SFC64(SeedSequence(seed, spawn_key=(i // 256, i % 256)))."""
    sampler = CorrelatedSampler(small, 500e6, "exponential", 1e-6, "lognormal")
    truncated = CorrelatedSampler(small, 500e6, "exponential", 1e-6, "truncnormal")
    assert sampler.embedding.method == "independent"
    g, E = sampler.gaussian(12, 250, 260), truncated.cells(12, 250, 260)
    for k, i in enumerate(range(250, 260)):
        rng = np.random.Generator(np.random.SFC64(np.random.SeedSequence(12, spawn_key=(i // 256, i % 256))))
        z = rng.standard_normal(small.nz * small.nx)
        np.testing.assert_array_equal(g[k], z.reshape(small.nz, small.nx))
        # truncated normal marginal: the same normals, each beyond +-3 redrawn from the same generator
        far = np.flatnonzero(np.abs(z) > 3)
        while far.size:
            z[far] = rng.standard_normal(far.size)
            far = far[np.abs(z[far]) > 3]
        np.testing.assert_array_equal(E[k], (small.young_modulus_pa + 500e6 * z).reshape(small.nz, small.nx))


def test_independent_truncated_cells_are_exactly_the_truncated_law(small: ModelParams) -> None:
    """Independent cells of the truncated normal are drawn by rejection: within +-3, KS, and gaussian() is N(0, 1)."""
    sampler = CorrelatedSampler(small, 800e6, "exponential", 1e-6)
    E = sampler.cells(2, 0, 400)
    e0 = small.young_modulus_pa
    assert E.min() >= e0 - 3 * 800e6 and E.max() <= e0 + 3 * 800e6
    assert stats.kstest(E.ravel(), stats.truncnorm(-3, 3, loc=e0, scale=800e6).cdf).pvalue > 1e-3
    g = sampler.gaussian(2, 0, 400)
    assert stats.kstest(g.ravel(), stats.norm.cdf).pvalue > 1e-3
    np.testing.assert_allclose(sampler.modulus(g), E, rtol=1e-12)  # T(gaussian) is the cells
    cols = sampler.columns(2, 0, 400) * small.pad_thickness_m / (small.dx_m * small.dz_m)
    np.testing.assert_allclose(cols, E.sum(axis=1), rtol=1e-12)


def test_threads_must_be_a_positive_whole_number(small: ModelParams) -> None:
    for bad in (0, -1, 1.5):
        with pytest.raises(InvalidParameterError) as err:
            CorrelatedSampler(small, 500e6, "exponential", 1e-3, threads=bad)  # type: ignore[arg-type]
        assert err.value.name == "threads"


def _periodic_covariance(sampler: CorrelatedSampler) -> np.ndarray:
    """Covariance of the drawn periodic field at every lag: ``Re ifft2`` of the kept ``lambda`` (plan's weights)."""
    from squeal_model.correlated import _Circulant

    plan = sampler._plan
    assert isinstance(plan, _Circulant)
    mz, mx = plan.shape
    power = np.zeros((mz, mx))
    power[plan.rows, plan.cols] = plan.scale**2  # lambda_k / M
    cov: np.ndarray = np.fft.ifft2(power).real * (mz * mx) + plan.shift
    return cov


@pytest.mark.parametrize(
    ("kernel", "length", "grid", "numbers"),
    [
        ("exponential", 1e-4, (240, 336), 80_640),  # l = one cell: the periodic grid is 3 x smaller
        ("exponential", 3e-4, (315, 420), 132_300),
        ("squared-exponential", 1e-3, (264, 360), 10_000),  # and only the frequencies that matter get noise
        ("squared-exponential", 3e-3, (384, 484), 3_000),
        ("exponential", 1e-3, (400, 600), 240_000),  # the minimal 2 (n - 1) grid, every frequency
    ],
)
def test_smaller_embeddings_on_the_paper_grid_are_exact(
    paper: ModelParams, kernel: str, length: float, grid: tuple[int, int], numbers: int
) -> None:
    """Short l: a periodic grid of n - 1 + reach points and dropped round-off eigenvalues keep rho at every lag."""
    sampler = CorrelatedSampler(paper, 500e6, kernel, length)
    e = sampler.embedding
    assert e.method == "circulant" and e.shape == grid and e.numbers_per_sample <= numbers, e
    assert e.covariance_error <= 1e-13
    cov = _periodic_covariance(sampler)
    mx = e.shape[1]
    i, j = np.arange(paper.nz)[:, None], np.arange(paper.nx)[None, :]
    target = correlation(kernel, np.hypot(i * paper.dz_m, j * paper.dx_m), length)
    # every lag between two cells, (di, dj) and (di, -dj): the periodic field has rho there
    np.testing.assert_allclose(cov[i, j], target, atol=1e-13, rtol=0)
    np.testing.assert_allclose(cov[i, (mx - j) % mx], target, atol=1e-13, rtol=0)


@pytest.mark.parametrize(("kernel", "length"), [("exponential", 1e-4), ("squared-exponential", 3.2e-3)])
def test_short_and_sparse_embeddings_reproduce_rho_between_every_two_cells(
    small: ModelParams, kernel: str, length: float
) -> None:
    """The sampler's linear map itself (short periodic grid; sparse spectrum) gives rho between every two cells."""
    from squeal_model.correlated import _Circulant

    sampler = CorrelatedSampler(small, 100e6, kernel, length)
    plan = sampler._plan
    assert isinstance(plan, _Circulant)
    assert plan.shape[0] < 2 * (small.nz - 1) or plan.layout != "dense"
    np.testing.assert_allclose(
        _implied_covariance(sampler), _target_covariance(small, kernel, length), atol=1e-12, rtol=0
    )


def test_circulant_layouts_give_the_same_fields(paper: ModelParams) -> None:
    """Noise on kept frequencies only: the FFT of just their rows equals the FFT of the full grid."""
    import dataclasses

    from squeal_model.correlated import _Circulant

    sampler = CorrelatedSampler(paper, 500e6, "squared-exponential", 1e-3)
    plan = sampler._plan
    assert isinstance(plan, _Circulant) and plan.layout == "rows"  # 95 of 264 rows hold a kept frequency
    noise = np.random.default_rng(3).standard_normal((3, plan.numbers_per_unit))
    rows = plan.fields(noise.copy())
    full = dataclasses.replace(plan, layout="scatter").fields(noise.copy())
    np.testing.assert_allclose(rows, full, atol=1e-13, rtol=0)
    assert CorrelatedSampler(paper, 500e6, "squared-exponential", 3e-4)._plan.layout == "scatter"  # type: ignore[union-attr]
