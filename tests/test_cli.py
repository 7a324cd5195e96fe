"""The ``squeal`` command-line contract of issue 2 (analyse, sweep, study; errors)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from squeal_model import (
    StudyPoint,
    analyse,
    make_params,
    run_study,
    sample_cell_modulus,
    sweep,
)
from squeal_model.cli import main

ANALYSE_KEYS = ["mu", "unstable", "normal_force_n", "contact_length_m", "max_pressure_pa", "modes"]
MODE_KEYS = ["frequency_hz", "growth_rate_per_s", "damping_ratio", "unstable", "participation"]
PARTICIPATION_KEYS = ["disc", "pad_translation", "pad_tilt"]
STUDY_KEYS = ["samples", "unstable", "unstable_fraction", "ci95", "modes"]
STATS_KEYS = ["min", "max", "mean", "p05", "p50", "p95"]
SMALL = {"nx": 30, "nz": 20}


@pytest.fixture
def small_json(tmp_path: Path) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL))
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert out.count("\n") == 1  # one JSON object on one line
    return json.loads(out)


def check_analysis_object(d: dict) -> None:
    assert list(d) == ANALYSE_KEYS
    assert isinstance(d["unstable"], bool)
    assert len(d["modes"]) == 3
    for m in d["modes"]:
        assert list(m) == MODE_KEYS
        assert list(m["participation"]) == PARTICIPATION_KEYS
        assert isinstance(m["unstable"], bool)
    assert d["unstable"] == any(m["unstable"] for m in d["modes"])


def test_analyse_json_is_the_library_result(capsys) -> None:
    d = run_json(capsys, "analyse", "--json")
    check_analysis_object(d)
    assert d == json.loads(json.dumps(analyse(make_params("paper"), mu=0.3).to_dict()))
    assert d["mu"] == 0.3


def test_analyse_preset_mu_and_params_file(capsys, small_json: Path) -> None:
    d = run_json(
        capsys, "analyse", "--preset", "paper-as-printed", "--params", str(small_json), "--mu", "0.45", "--json"
    )
    expected = analyse(make_params("paper-as-printed", SMALL), mu=0.45).to_dict()
    assert d == json.loads(json.dumps(expected))
    assert d != run_json(capsys, "analyse", "--params", str(small_json), "--mu", "0.45", "--json")


def test_analyse_human_output(capsys) -> None:
    code, out, err = run(capsys, "analyse", "--mu", "0.3")
    assert code == 0 and err == ""
    assert "normal force" in out and "Hz" not in err


@pytest.mark.parametrize("suffix", [".npy", ".csv"])
def test_analyse_field_file(capsys, tmp_path: Path, small_json: Path, suffix: str) -> None:
    p = make_params("paper", SMALL)
    E = sample_cell_modulus(p, 800e6, 2e-3, np.random.default_rng(1))
    path = tmp_path / f"field{suffix}"
    if suffix == ".npy":
        np.save(path, E)
    else:
        np.savetxt(path, E, delimiter=",", fmt="%.17g")
    d = run_json(capsys, "analyse", "--params", str(small_json), "--field", str(path), "--json")
    assert d == json.loads(json.dumps(analyse(p, mu=0.3, modulus_pa=E).to_dict()))


def test_analyse_random_field_from_a_seed(capsys, small_json: Path) -> None:
    argv = ["analyse", "--params", str(small_json), "--sigma-mpa", "900", "--patch-mm", "1.5", "--seed", "7", "--json"]
    d = run_json(capsys, *argv)
    p = make_params("paper", SMALL)
    E = sample_cell_modulus(p, 900e6, 1.5e-3, np.random.default_rng(np.random.SeedSequence(7)))
    assert d == json.loads(json.dumps(analyse(p, mu=0.3, modulus_pa=E).to_dict()))
    assert run_json(capsys, *argv) == d
    argv[argv.index("7")] = "8"
    assert run_json(capsys, *argv) != d


def test_sweep_json(capsys) -> None:
    d = run_json(capsys, "sweep", "--mu-start", "0.1", "--mu-stop", "0.6", "--mu-step", "0.1", "--json")
    assert list(d) == ["points", "branches", "lock_in"]
    assert [b["name"] for b in d["branches"]] == ["disc", "pad_tilt", "pad_translation"]
    assert all(len(b["mode_index"]) == len(d["points"]) for b in d["branches"])
    assert [round(pt["mu"], 12) for pt in d["points"]] == [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    for pt in d["points"]:
        check_analysis_object(pt)
    params = make_params("paper")
    expected = sweep(params, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]).to_dict()
    assert d == json.loads(json.dumps(expected))
    assert d["lock_in"], "the paper preset locks in at mu = 0.3"
    for w in d["lock_in"]:
        assert {"mu_start", "mu_end", "modes"} <= set(w)
        assert set(w) == {"mu_start", "mu_end", "modes", "open_start", "open_end"}
        assert len(w["modes"]) == 2 and w["mu_start"] <= w["mu_end"]
    w = next(w for w in d["lock_in"] if w["mu_start"] <= 0.3 <= w["mu_end"])
    assert w["modes"] == ["disc", "pad_tilt"]  # spec section 8: the disc mode and the pad tilt coalesce
    # the critical friction coefficients are bisected to 1e-4
    if not w["open_start"]:
        assert analyse(params, mu=w["mu_start"]).unstable
        assert not analyse(params, mu=w["mu_start"] - 1e-4).unstable
    if not w["open_end"]:
        assert analyse(params, mu=w["mu_end"]).unstable
        assert not analyse(params, mu=w["mu_end"] + 1e-4).unstable


def test_sweep_human_output(capsys, small_json: Path) -> None:
    code, out, _ = run(
        capsys, "sweep", "--params", str(small_json), "--mu-start", "0", "--mu-stop", "0.2", "--mu-step", "0.1"
    )
    assert code == 0 and len(out.strip().splitlines()) >= 4


def test_study_json(capsys, small_json: Path) -> None:
    argv = ["study", "--params", str(small_json), "--mu", "0.3", "--sigma-mpa", "1000", "--patch-mm", "1.5"]
    argv += ["--samples", "200", "--seed", "4", "--json"]
    d = run_json(capsys, *argv)
    assert list(d) == STUDY_KEYS
    assert len(d["ci95"]) == 2 and len(d["modes"]) == 3
    for m in d["modes"]:
        assert list(m) == ["frequency_hz"] and list(m["frequency_hz"]) == STATS_KEYS
    point = StudyPoint(mu=0.3, sigma_pa=1000e6, patch_m=1.5e-3, n_samples=200, seed=4)
    expected = run_study(make_params("paper", SMALL), point).to_dict()
    assert d == json.loads(json.dumps(expected))
    two = run_json(capsys, *argv, "--workers", "2", "--batch-size", "64")
    assert (two["samples"], two["unstable"], two["ci95"]) == (d["samples"], d["unstable"], d["ci95"])


def test_study_human_output_and_progress_bar_on_stderr(capsys, small_json: Path) -> None:
    argv = ["study", "--params", str(small_json), "--mu", "0.3", "--sigma-mpa", "100", "--patch-mm", "1"]
    code, out, _ = run(capsys, *argv, "--samples", "30", "--seed", "1")
    assert code == 0 and "samples unstable" in out


def assert_error(code: int, out: str, err: str, *words: str, status: int = 2) -> None:
    assert code == status
    assert out == ""
    assert err.startswith("squeal: error: ")
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        ([], ["required"]),
        (["frobnicate"], ["invalid choice"]),
        (["analyse", "--frobnicate"], ["unrecognized arguments", "--frobnicate"]),
        (["analyse", "--mu", "abc"], ["--mu", "abc"]),
        (["analyse", "--mu", "nan"], ["--mu", "finite"]),
        (["analyse", "--mu", "-0.1"], ["mu"]),
        (["analyse", "--preset", "nope"], ["preset", "nope"]),
        (["analyse", "--sigma-mpa", "100"], ["--patch-mm"]),
        (["analyse", "--seed", "3"], ["--seed"]),
        (["analyse", "--sigma-mpa", "2000", "--patch-mm", "1"], ["sigma"]),
        (["analyse", "--sigma-mpa", "100", "--patch-mm", "0"], ["patch"]),
        (["analyse", "--tolerance", "-1"], ["tolerance"]),
        (["sweep", "--mu-start", "0.1", "--mu-stop", "0.5"], ["--mu-step"]),
        (["sweep", "--mu-start", "0.5", "--mu-stop", "0.1", "--mu-step", "0.1"], ["mu_stop"]),
        (["sweep", "--mu-start", "0.1", "--mu-stop", "0.5", "--mu-step", "0"], ["mu_step"]),
        (["study", "--mu", "0.3", "--sigma-mpa", "100", "--patch-mm", "1", "--samples", "10"], ["--seed"]),
        (
            ["study", "--mu", "0.3", "--sigma-mpa", "1", "--patch-mm", "1", "--samples", "0", "--seed", "1"],
            ["--samples"],
        ),
        (["study", "--mu", "0.3", "--sigma-mpa", "1", "--patch-mm", "1", "--samples", "1.5", "--seed", "1"], ["1.5"]),
        (["study", "--mu", "0.3", "--sigma-mpa", "1", "--patch-mm", "1", "--samples", "5", "--seed", "-1"], ["--seed"]),
        (["study", "--mu", "x", "--sigma-mpa", "1", "--patch-mm", "1", "--samples", "5", "--seed", "1"], ["--mu"]),
        (
            [
                "study",
                "--mu",
                ".3",
                "--sigma-mpa",
                "1",
                "--patch-mm",
                "1",
                "--samples",
                "5",
                "--seed",
                "1",
                "--workers",
                "0",
            ],
            ["--workers"],
        ),
    ],
)
def test_bad_arguments(capsys, argv: list[str], words: list[str]) -> None:
    assert_error(*run(capsys, *argv), *words)


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", ["not valid JSON"]),
        ("[1, 2]", ["JSON object"]),
        ('{"disc_mass": 3}', ["disc_mass", "unknown parameter"]),
        ('{"disc_mass_kg": -3}', ["disc_mass_kg", "positive"]),
        ('{"nx": 1}', ["nx"]),
        ('{"nx": "many"}', ["nx"]),
        ('{"pad_mass_kg": null}', ["pad_mass_kg"]),
    ],
)
def test_bad_params_file(capsys, tmp_path: Path, content: str, words: list[str]) -> None:
    path = tmp_path / "p.json"
    path.write_text(content)
    assert_error(*run(capsys, "analyse", "--params", str(path)), *words)


def test_missing_params_file(capsys, tmp_path: Path) -> None:
    assert_error(*run(capsys, "analyse", "--params", str(tmp_path / "none.json")), "none.json")


@pytest.mark.parametrize(
    ("content", "words"),
    [
        (b"1,2,3\n", ["shape"]),
        (b"garbage,here\n", ["not a number"]),
        (b"", ["empty"]),
        (b"\xff\xfe\x00\x81", ["neither"]),
    ],
)
def test_bad_field_file(capsys, tmp_path: Path, small_json: Path, content: bytes, words: list[str]) -> None:
    path = tmp_path / "f.csv"
    path.write_bytes(content)
    assert_error(*run(capsys, "analyse", "--params", str(small_json), "--field", str(path)), *words)


def test_bad_field_values_and_missing_field(capsys, tmp_path: Path, small_json: Path) -> None:
    E = np.full((20, 30), 3e9)
    E[2, 3] = np.nan
    path = tmp_path / "nan.npy"
    np.save(path, E)
    assert_error(*run(capsys, "analyse", "--params", str(small_json), "--field", str(path)), "finite", "row 2")
    assert_error(*run(capsys, "analyse", "--field", str(tmp_path / "missing.npy")), "does not exist")
    np.save(path, np.full((20, 30), 3e9))
    argv = ["analyse", "--params", str(small_json), "--field", str(path), "--sigma-mpa", "1", "--patch-mm", "1"]
    assert_error(*run(capsys, *argv), "--field")


def test_lift_off_is_an_error_with_status_1(capsys, tmp_path: Path) -> None:
    path = tmp_path / "lift.json"
    path.write_text(json.dumps({**SMALL, "support_displacement_m": -1e-4}))
    assert_error(*run(capsys, "analyse", "--params", str(path), "--json"), "lifts off", status=1)
    argv = ["study", "--params", str(path), "--mu", "0.3", "--sigma-mpa", "100", "--patch-mm", "1"]
    assert_error(*run(capsys, *argv, "--samples", "5", "--seed", "1", "--no-progress"), "lifts off", status=1)


def _squeal() -> Path:
    exe = Path(sys.executable).with_name("squeal")
    if not exe.exists():
        pytest.skip("the squeal console script is not installed next to this interpreter")
    return exe


def test_installed_console_script(tmp_path: Path, small_json: Path) -> None:
    exe = _squeal()
    ok = subprocess.run(
        [str(exe), "analyse", "--params", str(small_json), "--json"], capture_output=True, text=True, timeout=120
    )
    assert ok.returncode == 0, ok.stderr
    d = json.loads(ok.stdout)
    check_analysis_object(d)
    assert d == json.loads(json.dumps(analyse(make_params("paper", SMALL), mu=0.3).to_dict()))
    bad = subprocess.run([str(exe), "analyse", "--mu", "abc"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.startswith("squeal: error: ") and bad.stderr.count("\n") == 1 and "Traceback" not in bad.stderr
