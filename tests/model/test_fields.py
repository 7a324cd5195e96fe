"""Random patch fields (spec section 5): exact area weighting, moments, truncation, aggregates."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.stats

from squeal_model import (
    InvalidParameterError,
    ModelParams,
    PatchSampler,
    StudyPoint,
    make_params,
    sample_cell_modulus,
    sample_column_stiffness,
    sample_range,
    truncated_normal_pdf,
    wilson_interval,
)
from squeal_model.fields import TRUNCATED_VARIANCE

from . import reference as ref

SIGMA = 900e6


def _coarse(**overrides: float) -> ModelParams:
    return make_params("paper", {"nx": 30, "nz": 20, **overrides})


# pad 30 x 20 mm on 30 x 20 cells of 1 mm (0.7, 1.3 and 0.03 mm do not divide 1 mm), a 6 x 5 mm pad on
# 9 x 7 cells for a 7 mm patch beyond the pad, and 45 mm beyond the full pad
GEOMETRIES = [
    ("0.7mm", _coarse(), 0.7e-3),
    ("1.3mm", _coarse(), 1.3e-3),
    ("2.6mm-odd-grid", make_params("paper", {"nx": 37, "nz": 13}), 2.6e-3),
    ("7mm-beyond-pad", _coarse(nx=9, nz=7, pad_length_m=0.006, pad_width_m=0.005), 7e-3),
    ("45mm-beyond-pad", _coarse(), 45e-3),
    ("0.03mm-subcell", _coarse(), 0.03e-3),
]
IDS = [g[0] for g in GEOMETRIES]


def _responses(sampler: PatchSampler) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and the responses of the sampler's output to each of its random numbers.

    The output is affine in the numbers (aggregate normals, truncated normals), so
    probing with unit vectors recovers the exact linear map.
    """
    nn, nt = sampler.n_normal, sampler.n_truncated

    def out(normals: np.ndarray, truncated: np.ndarray) -> np.ndarray:
        G = sampler.group_sums(normals, truncated)
        res = sampler.columns_from_sums(G) if sampler.cells == "columns" else sampler.cells_from_sums(G)
        return res.reshape(res.shape[0], -1)

    mean = out(np.zeros((1, nn)), np.zeros((1, nt)))[0]
    r_normal = out(np.eye(nn), np.zeros((nn, nt))) - mean if nn else np.zeros((0, mean.size))
    r_trunc = out(np.zeros((nt, nn)), np.eye(nt)) - mean if nt else np.zeros((0, mean.size))
    return mean, r_normal, r_trunc


def _exact_cell_covariance(p: ModelParams, patch: float, sigma: float) -> np.ndarray:
    """Brute force: ``Cov(E_ij, E_kl) = v sigma^2 sum_patches A_ij,p A_kl,p / (dx dz)^2``."""
    ox = ref.overlap_matrix(p.pad_length_m, p.nx, patch)
    oz = ref.overlap_matrix(p.pad_width_m, p.nz, patch)
    dx, dz = p.pad_length_m / p.nx, p.pad_width_m / p.nz
    return TRUNCATED_VARIANCE * sigma**2 * np.kron(oz @ oz.T, ox @ ox.T) / (dx * dz) ** 2


def _exact_column_covariance(p: ModelParams, patch: float, sigma: float) -> np.ndarray:
    ox = ref.overlap_matrix(p.pad_length_m, p.nx, patch)
    lz = ref.overlap_matrix(p.pad_width_m, 1, patch)[0]  # patch lengths along z
    return TRUNCATED_VARIANCE * sigma**2 * float(lz @ lz) * (ox @ ox.T) / p.pad_thickness_m**2


def test_truncated_variance_constant() -> None:
    assert abs(TRUNCATED_VARIANCE / scipy.stats.truncnorm(-3, 3).var() - 1) < 1e-12
    assert abs(TRUNCATED_VARIANCE / ref.TRUNC_VAR - 1) < 1e-14
    assert abs(TRUNCATED_VARIANCE - 0.97333) < 1e-5  # the spec's figure


def test_truncated_normal_pdf_integrates_to_one_inside_three_sigma() -> None:
    e = np.linspace(3000e6 - 4 * SIGMA / 3, 3000e6 + 4 * SIGMA / 3, 200_001)
    pdf = truncated_normal_pdf(e, 3000e6, SIGMA / 3)
    assert np.trapezoid(pdf, e) == pytest.approx(1.0, abs=1e-6)
    assert np.all(pdf[np.abs(e - 3000e6) > SIGMA] == 0)


@pytest.mark.parametrize(("name", "p", "patch"), GEOMETRIES, ids=IDS)
@pytest.mark.parametrize("aggregate", [16.0, math.inf], ids=["default", "patch-by-patch"])
def test_cell_field_moments_are_the_exact_area_weighted_ones(name, p, patch, aggregate) -> None:
    if aggregate == math.inf and patch < 0.1e-3:
        pytest.skip("a million patches: patch-by-patch is infeasible here, as the spec says")
    sampler = PatchSampler(p, SIGMA, patch, cells="cells", min_aggregate_count=aggregate)
    mean, rn, rt = _responses(sampler)
    np.testing.assert_allclose(mean, p.young_modulus_pa, rtol=1e-12)
    cov = rn.T @ rn + TRUNCATED_VARIANCE * rt.T @ rt
    exact = _exact_cell_covariance(p, patch, SIGMA)
    np.testing.assert_allclose(cov, exact, rtol=1e-9, atol=1e-9 * exact.max())


@pytest.mark.parametrize(("name", "p", "patch"), GEOMETRIES, ids=IDS)
def test_column_stiffness_moments_are_exact(name, p, patch) -> None:
    sampler = PatchSampler(p, SIGMA, patch, cells="columns")
    mean, rn, rt = _responses(sampler)
    np.testing.assert_allclose(mean, p.young_modulus_pa * p.pad_length_m / p.nx * p.pad_width_m / p.pad_thickness_m)
    cov = rn.T @ rn + TRUNCATED_VARIANCE * rt.T @ rt
    exact = _exact_column_covariance(p, patch, SIGMA)
    np.testing.assert_allclose(cov, exact, rtol=1e-9, atol=1e-9 * exact.max())


@pytest.mark.parametrize(("name", "p", "patch"), [g for g in GEOMETRIES if g[2] > 0.1e-3], ids=IDS[:-1])
def test_patch_by_patch_field_is_the_brute_force_area_weighted_mean(name, p, patch) -> None:
    """Every random number drawn patch by patch moves exactly one patch's footprint."""
    sampler = PatchSampler(p, SIGMA, patch, cells="cells", min_aggregate_count=math.inf)
    assert sampler.n_normal == 0
    _, _, rt = _responses(sampler)
    ox = ref.overlap_matrix(p.pad_length_m, p.nx, patch)
    oz = ref.overlap_matrix(p.pad_width_m, p.nz, patch)
    n_patches = ox.shape[1] * oz.shape[1]
    assert rt.shape[0] == n_patches
    # brute force footprints: the field of a unit (sigma) patch, one patch at a time
    dx, dz = p.pad_length_m / p.nx, p.pad_width_m / p.nz
    footprints = []
    for a in range(oz.shape[1]):
        for b in range(ox.shape[1]):
            footprints.append(SIGMA * np.outer(oz[:, a], ox[:, b]).ravel() / (dx * dz))
    B = np.array(footprints)
    unit = B / np.linalg.norm(B, axis=1)[:, None]
    match = np.argmax((rt / np.linalg.norm(rt, axis=1)[:, None]) @ unit.T, axis=1)  # cosine similarity
    assert sorted(match.tolist()) == list(range(n_patches))  # one-to-one
    np.testing.assert_allclose(rt, B[match], rtol=1e-9, atol=1e-9 * B.max())
    # and a random field is the brute-force field of its patch values
    rng = np.random.default_rng(7)
    t = sampler.draw_normals(rng, 1)[1][0]
    values = np.zeros(n_patches)
    values[match] = p.young_modulus_pa + SIGMA * t
    E = sampler.cells_from_sums(sampler.group_sums(np.zeros((1, 0)), t[None]))[0]
    brute = ref.patch_field(p, patch, values.reshape(oz.shape[1], ox.shape[1]))
    np.testing.assert_allclose(E, brute, rtol=1e-12)


@pytest.mark.parametrize("patch", [0.7e-3, 1.3e-3, 7e-3, 45e-3])
def test_patch_by_patch_draws_never_leave_three_sigma(patch: float) -> None:
    p = _coarse()
    e0 = p.young_modulus_pa
    sampler = PatchSampler(p, 1000e6, patch, cells="cells", min_aggregate_count=math.inf)
    rng = np.random.default_rng(3)
    normals, truncated = sampler.draw_normals(rng, 400)
    assert normals.shape == (400, 0)
    assert np.all(np.abs(truncated) <= 3.0)
    assert np.abs(truncated).max() > 2.5  # the tails are populated (not clipped to a narrower range)
    fields = sampler.cells_from_sums(sampler.group_sums(normals, truncated))
    assert fields.min() >= e0 - 3 * 1000e6 * (1 + 1e-12)
    assert fields.max() <= e0 + 3 * 1000e6 * (1 + 1e-12)
    # the extreme draws reach the bounds exactly
    for sign in (-1.0, 1.0):
        edge = sampler.cells_from_sums(sampler.group_sums(normals[:1], np.full((1, sampler.n_truncated), 3.0 * sign)))
        np.testing.assert_allclose(edge, e0 + sign * 3000e6, rtol=1e-12, atol=1e-12 * e0)
    cols = sample_column_stiffness(p, 1000e6, patch, 300, rng, min_aggregate_count=math.inf)
    k0 = e0 * p.pad_length_m / p.nx * p.pad_width_m / p.pad_thickness_m
    assert cols.min() >= k0 * (1 - 1.0) * (1 - 1e-12)  # E0 - 3 sigma = 0 here
    assert cols.max() <= k0 * 2.0 * (1 + 1e-12)


def test_the_aggregate_rule_follows_the_effective_count(paper) -> None:
    # 1 mm patches: 20 per patch column along z (count 20 >= 16): one normal per patch column
    agg = PatchSampler(paper, SIGMA, 1e-3)
    assert agg.n_truncated == 0 and agg.n_normal == 30
    # 1.5 mm: 13 1/3 patches per patch column (count 13.6 < 16): every patch is drawn
    each = PatchSampler(paper, SIGMA, 1.5e-3)
    assert each.n_normal == 0 and each.n_truncated == 20 * 14
    # 1 um patches: 100 per column width, 20000 along z: one normal per column
    tiny = PatchSampler(paper, SIGMA, 1e-6)
    assert tiny.n_truncated == 0 and tiny.n_normal == paper.nx


@pytest.mark.parametrize(("patch", "aggregate"), [(1.3e-3, 16.0), (1.3e-3, math.inf), (0.05e-3, 16.0), (9e-3, 16.0)])
def test_sampled_column_moments_match_the_exact_formulas(patch: float, aggregate: float) -> None:
    p = _coarse()
    n = 20_000
    k = sample_column_stiffness(p, SIGMA, patch, n, np.random.default_rng(21), min_aggregate_count=aggregate)
    mean = p.young_modulus_pa * p.pad_length_m / p.nx * p.pad_width_m / p.pad_thickness_m
    var = np.diag(_exact_column_covariance(p, patch, SIGMA))
    z_mean = (k.mean(axis=0) - mean) / np.sqrt(var / n)
    assert np.abs(z_mean).max() < 5
    rel = k.var(axis=0, ddof=1) / var - 1
    assert np.abs(rel).max() < 5 * math.sqrt(2 / n) * 1.5
    # the total (normal force drives it) has the exact variance too
    total = k.sum(axis=1)
    exact_total = _exact_column_covariance(p, patch, SIGMA).sum()
    assert abs(total.var(ddof=1) / exact_total - 1) < 5 * math.sqrt(2 / n)


def _ks_pvalues(a: np.ndarray, b: np.ndarray, p: ModelParams) -> list[float]:
    x = ref.cell_x(p)
    stats = [
        (a[:, 0], b[:, 0]),
        (a[:, p.nx // 2], b[:, p.nx // 2]),
        (a[:, -1], b[:, -1]),
        (a.sum(axis=1), b.sum(axis=1)),
        (a @ x, b @ x),
        (a @ x**2, b @ x**2),
    ]
    return [float(scipy.stats.ks_2samp(u, v).pvalue) for u, v in stats]


@pytest.mark.parametrize(
    ("grid", "patch"),
    [({}, 1e-3), ({"nx": 30, "nz": 20}, 0.25e-3), ({"nx": 30, "nz": 20}, 1e-3)],
    ids=["paper-1mm", "coarse-0.25mm", "coarse-1mm"],
)
def test_aggregate_and_patch_by_patch_columns_agree_in_distribution(grid, patch: float) -> None:
    p = make_params("paper", grid)
    n = 3000
    agg = sample_column_stiffness(p, 1000e6, patch, n, np.random.default_rng(100))
    each = np.concatenate(
        [
            sample_column_stiffness(p, 1000e6, patch, n // 3, rng, min_aggregate_count=math.inf)
            for rng in np.random.default_rng(200).spawn(3)
        ]
    )
    assert PatchSampler(p, 1000e6, patch).n_normal > 0  # the default really aggregates here
    pvalues = _ks_pvalues(agg, each, p)
    assert min(pvalues) > 1e-3, pvalues


def test_ks_check_detects_a_wrong_variance() -> None:
    """The distribution check has power: 10 % less spread is rejected."""
    p = make_params("paper", {"nx": 30, "nz": 20})
    a = sample_column_stiffness(p, 1000e6, 1e-3, 3000, np.random.default_rng(1))
    b = sample_column_stiffness(p, 900e6, 1e-3, 3000, np.random.default_rng(2), min_aggregate_count=math.inf)
    assert min(_ks_pvalues(a, b, p)) < 1e-3


def test_aggregate_and_patch_by_patch_give_the_same_unstable_fraction(paper) -> None:
    point = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1e-3, n_samples=1000, seed=8)
    agg = sample_range(paper, point, 0, point.n_samples)
    each = sample_range(
        paper,
        StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1e-3, n_samples=1000, seed=9),
        0,
        1000,
        sampler=PatchSampler(paper, 1000e6, 1e-3, min_aggregate_count=math.inf),
    )
    n1, n2 = int(agg.unstable.sum()), int(each.unstable.sum())
    assert 50 < n1 < 950  # a fraction that can disagree
    lo1, hi1 = wilson_interval(n1, 1000)
    lo2, hi2 = wilson_interval(n2, 1000)
    assert lo1 <= hi2 and lo2 <= hi1, (n1, n2)
    # two-proportion z test at the 0.1 % level
    pooled = (n1 + n2) / 2000
    z = (n1 - n2) / 1000 / math.sqrt(pooled * (1 - pooled) * 2 / 1000)
    assert abs(z) < 3.29


def test_sample_cell_modulus_is_reproducible_and_its_columns_are_consistent(small) -> None:
    a = sample_cell_modulus(small, 500e6, 1.5e-3, np.random.default_rng(np.random.SeedSequence(4)))
    b = sample_cell_modulus(small, 500e6, 1.5e-3, np.random.default_rng(np.random.SeedSequence(4)))
    c = sample_cell_modulus(small, 500e6, 1.5e-3, np.random.default_rng(np.random.SeedSequence(5)))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.shape == (small.nz, small.nx)


@pytest.mark.parametrize(
    ("sigma", "patch", "name"),
    [
        (-1.0, 1e-3, "sigma_pa"),
        (1001e6, 1e-3, "sigma_pa"),
        (math.nan, 1e-3, "sigma_pa"),
        (math.inf, 1e-3, "sigma_pa"),
        (100e6, 0.0, "patch_m"),
        (100e6, -1e-3, "patch_m"),
        (100e6, math.nan, "patch_m"),
        (100e6, 1e-12, "patch_m"),
        ("100", 1e-3, "sigma_pa"),
        (True, 1e-3, "sigma_pa"),
    ],
)
def test_invalid_random_field_parameters(small, sigma, patch, name: str) -> None:
    with pytest.raises(InvalidParameterError, match=name) as info:
        sample_cell_modulus(small, sigma, patch, np.random.default_rng(0))
    assert info.value.name == name
    with pytest.raises(InvalidParameterError, match=name):
        sample_column_stiffness(small, sigma, patch, 2, np.random.default_rng(0))


def test_sigma_at_the_limit_e0_over_three_is_allowed(small) -> None:
    E = sample_cell_modulus(small, small.young_modulus_pa / 3, 1e-3, np.random.default_rng(0))
    assert E.min() >= 0


@pytest.mark.parametrize("patch_mm", [0.03, 0.07, 0.13, 0.7, 1.3, 2.6, 45.0])
def test_columns_spread_the_group_sums_exactly_as_the_sparse_product(patch_mm: float) -> None:
    """The gather of each column's group terms adds them in the sparse product's order, bit for bit."""
    p = _coarse()
    sampler = PatchSampler(p, SIGMA, patch_mm * 1e-3)
    G = sampler.group_sums(*sampler.draw_normals(np.random.default_rng(7), 40))
    spread = sampler._lx.spread()
    expected = np.asarray((spread @ G.sum(axis=2).T).T) / p.pad_thickness_m
    np.testing.assert_array_equal(sampler.columns_from_sums(G), expected)


def test_a_column_sampler_has_no_cell_maps(small) -> None:
    sampler = PatchSampler(small, SIGMA, 1e-3)
    with pytest.raises(InvalidParameterError, match="cells"):
        sampler.cells_from_sums(sampler.group_sums(*sampler.draw_normals(np.random.default_rng(1), 2)))
