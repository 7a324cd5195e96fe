"""Mode tracking in sweeps (spec section 14), streaming sweeps, and clean numbers in output."""

from __future__ import annotations

import json

import numpy as np
import pytest

from squeal_model import ModelParams, NoContactError, analyse, mu_grid, sweep
from squeal_model.cli import main
from squeal_model.tracking import branch_names, mac_matrices

STEPS = (0.05, 0.02, 0.01, 0.005, 0.002, 0.001, 0.0001)


@pytest.fixture(scope="module")
def sweeps(paper: ModelParams) -> dict[float, object]:
    return {step: sweep(paper, mu_grid(0.1, 1.0, step)) for step in STEPS}


def test_lock_in_names_and_ends_do_not_depend_on_the_step(sweeps: dict) -> None:
    # before tracking: step 0.01 named the pair `disc + pad_tilt`, 0.002 `mode1 + mode2`, and the end
    # moved from 0.3034 to 0.3035 with the step
    windows = {step: [(w.mu_start, w.mu_end, w.modes) for w in s.lock_in] for step, s in sweeps.items()}
    assert len({tuple(v) for v in windows.values()}) == 1, windows
    ((start, end, names),) = windows[0.01]
    assert names == ("disc", "pad_tilt")
    assert 0.2 < start <= 0.3 <= end < 0.4


def test_branches_are_named_once_and_followed_the_same_way_at_every_step(sweeps: dict) -> None:
    ends = {}
    for step, s in sweeps.items():
        assert s.branch_names == ("disc", "pad_tilt", "pad_translation")
        ends[step] = tuple(round(float(s.branch(n, s.frequency_hz)[-1]), 3) for n in s.branch_names)
    assert len(set(ends.values())) == 1, ends


def test_window_edges_are_lattice_points_of_the_precision(paper: ModelParams, sweeps: dict) -> None:
    (w,) = sweeps[0.01].lock_in
    for edge in (w.mu_start, w.mu_end):
        assert edge == pytest.approx(round(edge / 1e-4) * 1e-4, abs=1e-12)
    assert analyse(paper, mu=w.mu_start).unstable and not analyse(paper, mu=w.mu_start - 1e-4).unstable
    assert analyse(paper, mu=w.mu_end).unstable and not analyse(paper, mu=w.mu_end + 1e-4).unstable


def test_mac_and_names() -> None:
    m = np.array([1.0, 2.0, 3.0])
    v = np.eye(3, dtype=complex)[None]
    np.testing.assert_allclose(mac_matrices(m, v, v)[0], np.eye(3))
    np.testing.assert_allclose(mac_matrices(m, v, 2j * v)[0], np.eye(3))  # scale and phase do not matter
    # two modes dominated by the disc: the names stay distinct
    assert branch_names(np.array([[0.6, 0.3, 0.1], [0.5, 0.1, 0.4], [0.1, 0.8, 0.1]])) == (
        "disc",
        "pad_tilt",
        "pad_translation",
    )


def test_a_sweep_keeps_no_pressure_maps(paper: ModelParams, sweeps: dict) -> None:
    s = sweeps[0.0001]
    kept = sum(v.nbytes for v in vars_of(s) if isinstance(v, np.ndarray))
    assert kept / len(s) < 400  # bytes per point (a pressure map alone is 480 kB)
    point = s.points[2000]
    full = analyse(paper, mu=point.mu)
    assert point.max_pressure_pa == pytest.approx(full.equilibrium.max_pressure_pa, rel=1e-9)
    assert point.contact_length_m == pytest.approx(full.equilibrium.contact_length_m)
    assert [m.frequency_hz for m in point.modes] == pytest.approx([m.frequency_hz for m in full.modes], rel=1e-12)


def vars_of(s: object) -> list[object]:
    return [getattr(s, f) for f in s.__dataclass_fields__]  # type: ignore[attr-defined]


def test_no_negative_zero_in_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["analyse", "--mu", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "-0.000" not in out and "-0.00e+00" not in out
    assert "participation (fraction of kinetic energy)" in out
    assert main(["analyse", "--mu", "0.1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    for m in d["modes"]:
        assert not (m["growth_rate_per_s"] == 0 and np.signbit(m["growth_rate_per_s"]))
        assert not (m["damping_ratio"] == 0 and np.signbit(m["damping_ratio"]))
    assert main(["sweep", "--mu-start", "0.1", "--mu-stop", "0.2", "--mu-step", "0.05"]) == 0
    assert "-0.000" not in capsys.readouterr().out


def test_one_sample_lift_off_message_does_not_name_a_sample(paper: ModelParams) -> None:
    with pytest.raises(NoContactError) as info:
        analyse(paper.with_displacement(-1e-3), mu=0.3)
    assert str(info.value).startswith("no consistent contact at mu = 0.3")


def test_sweep_json_streams_the_library_object(capsys: pytest.CaptureFixture[str], paper: ModelParams) -> None:
    assert main(["sweep", "--mu-start", "0.25", "--mu-stop", "0.35", "--mu-step", "0.01", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d == json.loads(json.dumps(sweep(paper, mu_grid(0.25, 0.35, 0.01)).to_dict()))


def test_too_many_points_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--mu-start", "0", "--mu-stop", "1", "--mu-step", "1e-6"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("squeal: error: mu_step:") and err.count("\n") == 1
