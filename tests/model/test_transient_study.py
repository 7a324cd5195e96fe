"""Monte-Carlo studies with the transient (spec section 15): same samples as the modal study, the counts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from squeal_model import InvalidParameterError, StudyPoint, make_params, run_study, transient
from squeal_model.cli import main
from squeal_model.montecarlo import _column_draws, run_transient_study

PAPER = make_params("paper")


@pytest.fixture(scope="module")
def study() -> tuple[StudyPoint, object]:
    point = StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=300, seed=11)
    return point, run_transient_study(PAPER, point, max_duration_s=0.1, batch_size=128)


def test_same_samples_as_the_modal_study(study: tuple[StudyPoint, object]) -> None:
    point, r = study
    modal = run_study(PAPER, point)  # threaded, whole random-stream blocks: another path to the same samples
    np.testing.assert_array_equal(r.modal.unstable_mask, modal.unstable_mask)
    np.testing.assert_array_equal(r.modal.frequency_hz, modal.frequency_hz)
    np.testing.assert_array_equal(r.modal.growth_rate_per_s, modal.growth_rate_per_s)
    assert r.modal.to_dict() == modal.to_dict()


def test_each_sample_is_the_transient_of_its_field(study: tuple[StudyPoint, object]) -> None:
    point, r = study
    sampler = point.sampler(PAPER)
    unstable = np.flatnonzero(r.modal.unstable_mask)
    stable = np.flatnonzero(~r.modal.unstable_mask)
    assert unstable.size and stable.size
    for i in (int(unstable[0]), int(unstable[-1]), int(stable[0]), 257):
        k = _column_draws(sampler, point.seed, i, i + 1)[0]
        one = transient(PAPER, mu=0.3, column_stiffness=k, duration_s=0.1, stop_at_first_peak=True, name_branch=False)
        assert r.peak_velocity_m_per_s[i] == pytest.approx(one.peak_disc_velocity_m_per_s, rel=1e-9)
        assert r.first_peak_m[i] == pytest.approx(one.first_peak_disc_displacement_m, rel=1e-9)
        assert r.saturated[i] == one.stopped_at_first_peak


def test_counts_are_consistent(study: tuple[StudyPoint, object]) -> None:
    _, r = study
    d = r.to_dict()["transient"]
    n = r.modal.samples
    assert d["audible"] == int((r.peak_velocity_m_per_s > 1e-3).sum())
    lo, hi = d["audible_ci95"]
    assert lo <= d["audible_fraction"] <= hi
    unstable = r.modal.unstable_mask
    quiet = unstable & r.saturated & (r.peak_velocity_m_per_s <= 1e-3)
    assert d["unstable_quiet"] == int(quiet.sum())
    assert d["unstable_unsaturated"] == int((unstable & ~r.saturated).sum())
    # a sample the modes call stable may still grow: its last column in contact is compressed
    # by less than the perturbation, which opens it onto an unstable neighbouring contact set
    assert d["stable_audible"] == int((r.audible_mask & ~unstable).sum())
    assert d["audible"] + d["unstable_quiet"] + d["unstable_unsaturated"] >= int(unstable.sum())
    assert d["peak_velocity_m_per_s"]["p50"] > 0 and n == 300


def test_the_weak_instability_saturates_below_the_audible_threshold() -> None:
    """Spec section 15: mu = 0.2835 is unstable (96.6 1/s) and saturates at 1.772e-8 m and
    4.955e-4 m/s: the modes call every sample unstable, none is audible at 1e-3 m/s."""
    point = StudyPoint(mu=0.2835, sigma_pa=1.0, patch_m=1.5e-3, n_samples=4, seed=0)  # sigma 1 Pa: the homogeneous pad
    r = run_transient_study(PAPER, point)
    assert r.modal.unstable == 4
    assert r.saturated.all()
    np.testing.assert_allclose(r.first_peak_m, 1.772e-8, rtol=1e-3)
    np.testing.assert_allclose(r.peak_velocity_m_per_s, 4.955e-4, rtol=2e-4)
    d = r.to_dict()["transient"]
    assert d["audible"] == 0 and d["unstable_quiet"] == 4
    # 10 times louder at mu = 0.3
    loud = run_transient_study(PAPER, StudyPoint(mu=0.3, sigma_pa=1.0, patch_m=1.5e-3, n_samples=2, seed=0))
    assert loud.audible == 2
    np.testing.assert_allclose(loud.peak_velocity_m_per_s, 5.0e-3, rtol=0.01)


def test_short_maximum_durations_are_counted_apart() -> None:
    point = StudyPoint(mu=0.3, sigma_pa=1.0, patch_m=1.5e-3, n_samples=3, seed=0)
    r = run_transient_study(PAPER, point, max_duration_s=0.005)
    d = r.to_dict()["transient"]
    assert d["unstable_unsaturated"] == 3 and d["unstable_quiet"] == 0 and d["audible"] == 0


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"max_duration_s": 0.0}, "max_duration_s"),
        ({"max_duration_s": 20.0}, "max_duration_s"),
        ({"audible_velocity_m_per_s": -1.0}, "audible_velocity_m_per_s"),
    ],
)
def test_bad_input(kwargs: dict[str, float], name: str) -> None:
    point = StudyPoint(mu=0.3, sigma_pa=1.0, patch_m=1.5e-3, n_samples=2, seed=0)
    with pytest.raises(InvalidParameterError) as info:
        run_transient_study(PAPER, point, **kwargs)
    assert info.value.name == name


def test_cli_study_with_transient(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    argv = ["study", "--mu", "0.3", "--sigma-mpa", "500", "--patch-mm", "1.5", "--samples", "8", "--seed", "2"]
    code = main([*argv, "--transient-max-ms", "100", "--audible-velocity-m-per-s", "2e-3", "--json", "--no-progress"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)
    t = d["transient"]
    for key in (
        "audible",
        "audible_fraction",
        "audible_ci95",
        "unstable_quiet",
        "unstable_unsaturated",
        "peak_velocity_m_per_s",
        "max_duration_s",
        "audible_velocity_m_per_s",
    ):
        assert key in t
    assert t["max_duration_s"] == pytest.approx(0.1) and t["audible_velocity_m_per_s"] == 2e-3
    assert main([*argv, "--json", "--no-progress"]) == 0
    modal = json.loads(capsys.readouterr()[0])
    assert {k: d[k] for k in modal} == modal
    assert main([*argv, "--audible-velocity-m-per-s", "1e-3"]) == 2
    assert "needs --transient-max-ms" in capsys.readouterr()[1]
    assert main([*argv, "--transient-max-ms", "0"]) == 2
