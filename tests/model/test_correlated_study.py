"""Monte-Carlo studies over correlated fields (spec sections 6 and 11)."""

from __future__ import annotations

import numpy as np
import pytest

from squeal_model import CancelledError, InvalidParameterError, ModelParams, StudyPoint, analyse, run_study
from squeal_model.correlated import CorrelatedSampler
from squeal_model.fields import homogeneous_field


def _point(**changes: object) -> StudyPoint:
    values: dict[str, object] = {
        "mu": 0.3,
        "sigma_pa": 500e6,
        "kernel": "exponential",
        "correlation_m": 2e-3,
        "n_samples": 150,
        "seed": 4,
    }
    values.update(changes)
    return StudyPoint(**values)  # type: ignore[arg-type]


def test_result_does_not_depend_on_batches_or_workers(small: ModelParams) -> None:
    point = _point()
    ref = run_study(small, point)
    assert run_study(small, point, batch_size=7).to_dict() == ref.to_dict()
    assert run_study(small, point, workers=2, batch_size=33).to_dict() == ref.to_dict()
    assert run_study(small, point, threads=1).to_dict() == ref.to_dict()
    assert run_study(small, point, threads=3, batch_size=50).to_dict() == ref.to_dict()
    assert run_study(small, _point(seed=5)).to_dict() != ref.to_dict()


def test_run_study_threads_reach_the_correlated_sampler(small: ModelParams) -> None:
    from squeal_model.correlated import CorrelatedSampler as Sampler

    point = _point()
    sampler = point.sampler(small, threads=3)
    assert isinstance(sampler, Sampler) and sampler.threads == 3


def test_study_uses_the_samplers_fields(small: ModelParams) -> None:
    """Sample i of the study is the field CorrelatedSampler.cells gives for (seed, i)."""
    point = _point(n_samples=5, marginal="lognormal", kernel="squared-exponential", correlation_m=5e-3)
    result = run_study(small, point)
    E = CorrelatedSampler(small, 500e6, "squared-exponential", 5e-3, "lognormal").cells(4, 0, 5)
    for i in range(5):
        a = analyse(small, mu=0.3, modulus_pa=E[i])
        np.testing.assert_allclose(result.frequency_hz[i], [m.frequency_hz for m in a.modes], rtol=1e-9)
        assert bool(result.unstable_mask[i]) == a.unstable


def test_progress_and_cancellation(small: ModelParams) -> None:
    seen: list[tuple[int, int]] = []
    run_study(small, _point(n_samples=200), progress=lambda d, n: seen.append((d, n)))
    assert len(seen) >= 3 and seen[-1] == (200, 200)  # reported in small chunks, not once per 1024
    calls = []

    def cancelled() -> bool:
        calls.append(1)
        return len(calls) > 1

    with pytest.raises(CancelledError):
        run_study(small, _point(n_samples=200), cancelled=cancelled)


def test_long_correlation_is_a_homogeneous_random_pad(small: ModelParams) -> None:
    """l far beyond the pad: each sample behaves as a homogeneous pad of its own random modulus."""
    point = _point(kernel="squared-exponential", correlation_m=1000.0, n_samples=60, sigma_pa=900e6)
    result = run_study(small, point)
    E = CorrelatedSampler(small, 900e6, "squared-exponential", 1000.0).cells(4, 0, 60)
    flags = [analyse(small, mu=0.3, modulus_pa=homogeneous_field(small) * e.mean() / 3e9).unstable for e in E]
    assert np.mean(np.array(flags) == result.unstable_mask) >= 0.97
    assert 0 < result.unstable < 60  # the modulus decides: both outcomes occur at sigma = 900 MPa


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"patch_m": 1e-3}, "patch_m"),
        ({"correlation_m": None}, "correlation_m"),
        ({"kernel": None}, "kernel"),
        ({"kernel": None, "correlation_m": None}, "patch_m"),
        ({"kernel": None, "correlation_m": None, "patch_m": 1e-3, "marginal": "lognormal"}, "marginal"),
        ({"kernel": "matern"}, "kernel"),
        ({"correlation_m": -1.0}, "correlation_m"),
    ],
)
def test_invalid_points_name_the_problem(small: ModelParams, changes: dict[str, object], name: str) -> None:
    with pytest.raises(InvalidParameterError) as err:
        run_study(small, _point(**changes))
    assert err.value.name == name
