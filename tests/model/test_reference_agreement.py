"""The vectorised core agrees with the plain per-spring reference implementation to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import (
    StudyPoint,
    analyse,
    analyse_many,
    column_stiffness,
    complex_modes_batch,
    make_params,
    run_study,
    sample_range,
    solve_equilibrium_batch,
)
from squeal_model.fields import PatchSampler
from squeal_model.montecarlo import RNG_BLOCK

from . import reference as ref
from .conftest import FIELD_CASES, FieldCase

RTOL = 1e-9


def assert_equilibrium_matches(q: np.ndarray, start: int, stop: int, normal: float, r: ref.RefEquilibrium) -> None:
    assert (start, stop) == (r.start, r.stop)
    assert r.n_consistent == 1, "the reference found several consistent runs"
    np.testing.assert_allclose(q[:2], r.q[:2], rtol=RTOL)
    phi_scale = abs(r.q[1]) / 0.03
    np.testing.assert_allclose(q[2], r.q[2], rtol=RTOL, atol=RTOL * phi_scale)
    np.testing.assert_allclose(normal, r.normal_force, rtol=RTOL)


def test_the_reference_stiffness_sum_equals_its_spring_loop(small) -> None:
    rng = np.random.default_rng(3)
    E = small.young_modulus_pa * rng.uniform(0.2, 2.0, (small.nz, small.nx))
    k = ref.spring_stiffness(small, E)
    active = np.arange(small.nx) < 17
    np.testing.assert_allclose(
        ref.stiffness_matrix(small, k, active, 0.37), ref.stiffness_matrix_loops(small, k, active, 0.37), rtol=1e-13
    )


def test_analyse_agrees_with_the_reference(field_case: FieldCase) -> None:
    p, E, mu = field_case.params, field_case.modulus_pa, field_case.mu
    core = analyse(p, mu=mu, modulus_pa=E)
    r = ref.analyse(p, E, mu)
    eq = core.equilibrium
    assert_equilibrium_matches(eq.q, eq.active_start, eq.active_stop, eq.normal_force_n, r.equilibrium)
    np.testing.assert_allclose(eq.stiffness, r.equilibrium.stiffness, rtol=RTOL, atol=RTOL * np.abs(eq.stiffness).max())
    np.testing.assert_allclose(eq.contact_length_m, (r.equilibrium.stop - r.equilibrium.start) * p.pad_length_m / p.nx)
    np.testing.assert_allclose(
        eq.pressure_pa, r.equilibrium.pressure, rtol=RTOL, atol=RTOL * r.equilibrium.pressure.max()
    )
    np.testing.assert_allclose(core.to_dict()["max_pressure_pa"], r.equilibrium.pressure.max(), rtol=RTOL)
    ref.assert_modes_match(
        np.array([m.frequency_hz for m in core.modes]),
        np.array([m.growth_rate_per_s for m in core.modes]),
        r.modes,
        participation=np.array(
            [[m.participation[d] for d in ("disc", "pad_translation", "pad_tilt")] for m in core.modes]
        ),
        damping=np.array([m.damping_ratio for m in core.modes]),
        unstable=np.array([m.unstable for m in core.modes]),
        rtol=RTOL,
    )
    assert core.unstable == r.unstable


def test_batched_equilibrium_and_modes_agree_with_a_loop_over_samples() -> None:
    """One batch mixing fields whose contact opens at either edge, solved at several mu."""
    cases = [c for c in FIELD_CASES if c.params.nx == 30]
    p = cases[0].params
    fields = np.stack([c.modulus_pa for c in cases])
    mus = np.array([c.mu for c in cases])
    eq = solve_equilibrium_batch(p, column_stiffness(p, fields), mus)
    modes = complex_modes_batch(p, eq.stiffness, vectors=True)
    assert modes.participation is not None
    starts = set()
    for i, c in enumerate(cases):
        r = ref.analyse(p, c.modulus_pa, c.mu)
        assert_equilibrium_matches(
            eq.q[i], int(eq.start[i]), int(eq.stop[i]), float(eq.normal_force_n[i]), r.equilibrium
        )
        ref.assert_modes_match(
            modes.frequency_hz[i],
            modes.growth_rate_per_s[i],
            r.modes,
            participation=modes.participation[i],
            damping=modes.damping_ratio[i],
            unstable=modes.unstable[i],
        )
        starts.add((int(eq.start[i]) > 0, int(eq.stop[i]) < p.nx))
    # the batch really holds full contact, contact from the leading edge and from the trailing edge
    assert {(False, False), (False, True), (True, False)} <= starts


def test_analyse_many_agrees_with_the_reference_along_mu(small) -> None:
    rng = np.random.default_rng(11)
    from squeal_model import sample_cell_modulus

    E = sample_cell_modulus(small, 700e6, 2e-3, rng)
    mus = np.linspace(0.0, 0.8, 9)
    for mu, core in zip(mus, analyse_many(small, mus, modulus_pa=E), strict=True):
        r = ref.analyse(small, E, float(mu))
        eq = core.equilibrium
        assert_equilibrium_matches(eq.q, eq.active_start, eq.active_stop, eq.normal_force_n, r.equilibrium)
        ref.assert_modes_match(
            np.array([m.frequency_hz for m in core.modes]), np.array([m.growth_rate_per_s for m in core.modes]), r.modes
        )


def _study_columns(p, point: StudyPoint) -> np.ndarray:
    """Column stiffness of every sample of a study point, from its documented random streams."""
    sampler = PatchSampler(p, point.sigma_pa, point.patch_m)
    blocks = []
    for block in range((point.n_samples - 1) // RNG_BLOCK + 1):
        rng = np.random.default_rng(np.random.SeedSequence(point.seed, spawn_key=(block,)))
        blocks.append(sampler.columns_from_sums(sampler.group_sums(*sampler.draw_normals(rng, RNG_BLOCK))))
    return np.concatenate(blocks)[: point.n_samples]


@pytest.mark.parametrize(("sigma_mpa", "patch_mm"), [(1000.0, 1.5), (500.0, 0.05), (900.0, 5.0)])
def test_study_samples_agree_with_the_reference(sigma_mpa: float, patch_mm: float) -> None:
    p = make_params("paper", {"nx": 30, "nz": 20})
    point = StudyPoint(mu=0.3, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=300, seed=5)
    result = run_study(p, point, batch_size=97)
    part = sample_range(p, point, 250, 300)
    k = _study_columns(p, point)
    # a field with these column sums, spread evenly over the rows: the reference sees every spring
    dx, dz = p.pad_length_m / p.nx, p.pad_width_m / p.nz
    fields = np.repeat((k * p.pad_thickness_m / (dx * dz * p.nz))[:, None, :], p.nz, axis=1)
    refs = ref.analyse_samples(p, fields[:60], point.mu) + [
        ref.analyse(p, fields[i], point.mu) for i in range(250, 300)
    ]
    indices = list(range(60)) + list(range(250, 300))
    for i, r in zip(indices, refs, strict=True):
        ref.assert_modes_match(result.frequency_hz[i], result.growth_rate_per_s[i], r.modes)
        assert bool(result.unstable_mask[i]) == r.unstable
    np.testing.assert_allclose(part.frequency_hz, result.frequency_hz[250:300], rtol=1e-12)
    np.testing.assert_array_equal(part.unstable, result.unstable_mask[250:300])
    if patch_mm >= 1.0:  # the mixture is not trivial: both stable and unstable samples occur
        assert 0 < result.unstable < result.samples
