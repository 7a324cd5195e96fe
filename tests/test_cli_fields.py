"""CLI forms of issue 13: squeal field, and analyse/study with a correlated field (spec section 11)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from squeal_model import StudyPoint, analyse, make_params, run_study
from squeal_model.cli import main
from squeal_model.correlated import CorrelatedSampler

SMALL = {"nx": 30, "nz": 20}
PARAMS = make_params("paper", SMALL)


@pytest.fixture
def small_json(tmp_path: Path) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL))
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_field_writes_the_studys_correlated_fields(capsys, tmp_path, small_json) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "f.npy"
    argv = ["--sigma-mpa", "500", "--kernel", "exponential", "--correlation-mm", "2", "--seed", "7"]
    code, text, err = _run(capsys, "field", "--params", str(small_json), *argv, "--samples", "70", "--out", str(out))
    assert code == 0, err
    E = np.load(out)
    assert E.shape == (70, 20, 30) and E.dtype == np.float64
    np.testing.assert_array_equal(E, CorrelatedSampler(PARAMS, 500e6, "exponential", 2e-3).cells(7, 0, 70))
    # the study analyses exactly these fields: its sample i is the analysis of field i
    code, text, err = _run(
        capsys, "study", "--params", str(small_json), *argv, "--samples", "70", "--mu", "0.3", "--json", "--no-progress"
    )
    assert code == 0, err
    d = json.loads(text)
    flags = [analyse(PARAMS, mu=0.3, modulus_pa=e).unstable for e in E]
    assert d["unstable"] == sum(flags)
    point = StudyPoint(mu=0.3, sigma_pa=500e6, kernel="exponential", correlation_m=2e-3, n_samples=70, seed=7)
    assert d == json.loads(json.dumps(run_study(PARAMS, point).to_dict()))


def test_field_with_lognormal_marginal_and_patches(capsys, tmp_path, small_json) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "g.npy"
    argv = [
        "--sigma-mpa",
        "1500",
        "--kernel",
        "squared-exponential",
        "--correlation-mm",
        "3",
        "--marginal",
        "lognormal",
    ]
    assert (
        _run(capsys, "field", "--params", str(small_json), *argv, "--seed", "1", "--samples", "3", "--out", str(out))[0]
        == 0
    )
    assert (np.load(out) > 0).all()
    out = tmp_path / "p.npy"
    argv = ["--sigma-mpa", "500", "--patch-mm", "1.5", "--seed", "1", "--samples", "4", "--out", str(out)]
    assert _run(capsys, "field", "--params", str(small_json), *argv)[0] == 0
    E = np.load(out)
    assert E.shape == (4, 20, 30)
    assert (E >= 3000e6 - 1500e6).all() and (E <= 3000e6 + 1500e6).all() and E.std() > 100e6


def test_analyse_with_a_correlated_field_is_sample_zero(capsys, small_json) -> None:  # type: ignore[no-untyped-def]
    argv = ["--sigma-mpa", "800", "--kernel", "exponential", "--correlation-mm", "1", "--marginal", "lognormal"]
    code, text, err = _run(capsys, "analyse", "--params", str(small_json), *argv, "--seed", "5", "--json")
    assert code == 0, err
    E = CorrelatedSampler(PARAMS, 800e6, "exponential", 1e-3, "lognormal").cells(5, 0, 1)[0]
    assert json.loads(text) == json.loads(json.dumps(analyse(PARAMS, mu=0.3, modulus_pa=E).to_dict()))


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["study", "--mu", "0.3", "--sigma-mpa", "500", "--samples", "5", "--seed", "1"],
            "needs --patch-mm, or --kernel",
        ),
        (
            [
                "study",
                "--mu",
                "0.3",
                "--sigma-mpa",
                "500",
                "--patch-mm",
                "1",
                "--kernel",
                "exponential",
                "--samples",
                "5",
                "--seed",
                "1",
            ],
            "cannot be combined",
        ),
        (
            ["study", "--mu", "0.3", "--sigma-mpa", "500", "--kernel", "exponential", "--samples", "5", "--seed", "1"],
            "needs both --kernel and --correlation-mm",
        ),
        (
            [
                "study",
                "--mu",
                "0.3",
                "--sigma-mpa",
                "500",
                "--kernel",
                "cubic",
                "--correlation-mm",
                "1",
                "--samples",
                "5",
                "--seed",
                "1",
            ],
            "invalid choice",
        ),
        (
            [
                "study",
                "--mu",
                "0.3",
                "--sigma-mpa",
                "500",
                "--kernel",
                "exponential",
                "--correlation-mm",
                "-1",
                "--samples",
                "5",
                "--seed",
                "1",
            ],
            "correlation_m",
        ),
        (
            [
                "study",
                "--mu",
                "0.3",
                "--sigma-mpa",
                "1200",
                "--kernel",
                "exponential",
                "--correlation-mm",
                "1",
                "--samples",
                "5",
                "--seed",
                "1",
            ],
            "lognormal marginal",
        ),
        (
            [
                "field",
                "--sigma-mpa",
                "500",
                "--kernel",
                "exponential",
                "--correlation-mm",
                "1",
                "--seed",
                "1",
                "--samples",
                "2",
                "--out",
                "x.csv",
            ],
            "must end in .npy",
        ),
        (
            [
                "field",
                "--sigma-mpa",
                "500",
                "--kernel",
                "exponential",
                "--correlation-mm",
                "1",
                "--seed",
                "1",
                "--samples",
                "2",
                "--out",
                "/nonexistent-dir/x.npy",
            ],
            "cannot write",
        ),
        (["analyse", "--kernel", "exponential", "--correlation-mm", "1"], "needs --sigma-mpa"),
        (
            ["analyse", "--field", "f.npy", "--kernel", "exponential", "--correlation-mm", "1", "--sigma-mpa", "5"],
            "--field cannot",
        ),
    ],
)
def test_bad_field_options_are_one_line_errors(capsys, argv: list[str], message: str) -> None:  # type: ignore[no-untyped-def]
    code, _out, err = _run(capsys, *argv)
    assert code == 2
    assert err.startswith("squeal: error: ") and err.count("\n") == 1 and message in err, err


def test_geometry_through_params_file(capsys, tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "g.json"
    path.write_text(json.dumps({**SMALL, "chamfer_leading_m": 2e-3, "slot_width_m": -1e-3}))
    code, out, err = _run(capsys, "analyse", "--params", str(path))
    assert code == 2 and "slot_width_m" in err and err.count("\n") == 1
    path.write_text(json.dumps({**SMALL, "chamfer_leading_m": 3e-3}))
    code, out, err = _run(capsys, "analyse", "--params", str(path), "--json")
    assert code == 0, err
    assert json.loads(out)["contact_length_m"] < 0.027


@pytest.mark.parametrize(
    ("argv", "kind"),
    [
        (["--kernel", "exponential", "--correlation-mm", "2", "--marginal", "lognormal"], "CorrelatedField"),
        (["--patch-mm", "1.5"], "StudyPatchField"),
    ],
)
def test_field_goes_through_the_cores_field_source(  # type: ignore[no-untyped-def]
    capsys, tmp_path, small_json, monkeypatch, argv: list[str], kind: str
) -> None:
    """`squeal field` writes what the one field source gives (issue 9), for correlated and patch fields alike."""
    import squeal_model.field_source as fs

    calls: list[tuple[str, int, int]] = []
    cls = getattr(fs, kind)
    original = cls.cells

    def cells(self, params, start, stop):  # type: ignore[no-untyped-def]
        calls.append((type(self).__name__, start, stop))
        return original(self, params, start, stop)

    monkeypatch.setattr(cls, "cells", cells)
    out = tmp_path / "f.npy"
    common = ["--sigma-mpa", "500", "--seed", "7", "--samples", "5", "--out", str(out)]
    code, _, err = _run(capsys, "field", "--params", str(small_json), *argv, *common)
    assert code == 0, err
    assert calls == [(kind, 0, 5)]
    source = fs.study_fields(
        sigma_pa=500e6,
        seed=7,
        patch_m=1.5e-3 if kind == "StudyPatchField" else None,
        kernel="exponential" if kind == "CorrelatedField" else None,
        correlation_m=2e-3 if kind == "CorrelatedField" else None,
        marginal="lognormal" if kind == "CorrelatedField" else "truncnormal",
    )
    E = np.load(out)
    np.testing.assert_array_equal(E, original(source, PARAMS, 0, 5))
    np.testing.assert_array_equal(E[3], fs.resolve_field(PARAMS, dataclasses.replace(source, sample=3)))
