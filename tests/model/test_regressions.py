"""Regressions found in review: bit-identical studies for any batching, typed study points, Wilson bounds."""

from __future__ import annotations

import pytest

from squeal_model import InvalidParameterError, StudyPoint, make_params, run_study

POINT = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=1000, seed=12)


@pytest.mark.parametrize("batch_size", [1, 7, 64])
def test_batch_size_gives_a_bit_identical_study(batch_size: int) -> None:
    p = make_params("paper", {"nx": 30, "nz": 20})
    assert run_study(p, POINT, batch_size=batch_size).to_dict() == run_study(p, POINT, batch_size=1000).to_dict()


def test_workers_give_a_bit_identical_study() -> None:
    p = make_params("paper", {"nx": 30, "nz": 20})
    assert run_study(p, POINT, workers=2, batch_size=7).to_dict() == run_study(p, POINT).to_dict()


@pytest.mark.parametrize("mu", ["0.3", None])
def test_study_point_with_a_non_number_mu(mu: object) -> None:
    p = make_params("paper", {"nx": 30, "nz": 20})
    with pytest.raises(InvalidParameterError, match="mu"):
        run_study(p, StudyPoint(mu=mu, sigma_pa=1e8, patch_m=1e-3, n_samples=10, seed=0))  # type: ignore[arg-type]


def test_invalid_parameter_error_survives_pickling() -> None:
    import pickle

    err = pickle.loads(pickle.dumps(InvalidParameterError("mu", "bad value")))
    assert isinstance(err, InvalidParameterError)
    assert (err.name, err.message, str(err)) == ("mu", "bad value", "mu: bad value")


def test_mu_grid_with_a_vanishing_step_is_rejected() -> None:
    from squeal_model import mu_grid

    with pytest.raises(InvalidParameterError, match="mu_step"):
        mu_grid(0.0, 0.3, 5e-324)


@pytest.mark.parametrize("precision", [1e-300, 0.0, float("nan")])
def test_sweep_precision_below_float_resolution_is_rejected(precision: float) -> None:
    from squeal_model import mu_grid, sweep

    p = make_params("paper", {"nx": 30, "nz": 20})
    with pytest.raises(InvalidParameterError, match="precision"):
        sweep(p, mu_grid(0.1, 0.5, 0.05), precision=precision)
