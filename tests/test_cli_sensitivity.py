"""``squeal sensitivity`` (spec section 13) and damping parameters through ``--params`` (section 10)."""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from squeal_model import analyse, make_params, sample_cell_modulus, sensitivity
from squeal_model.cli import main

SMALL = {"nx": 60, "nz": 10}
KEYS = ["mu", "quantity", "pair", "value", "column_sensitivity_per_pa", "active"]


def _params_file(tmp_path: Path, values: dict[str, object]) -> Path:
    path = tmp_path / "params.json"
    path.write_text(json.dumps(values))
    return path


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_is_the_library_result(capsys, tmp_path: Path) -> None:
    path = _params_file(tmp_path, SMALL)
    code, out, err = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.3", "--json")
    assert code == 0, err
    assert out.count("\n") == 1
    d = json.loads(out)
    assert list(d) == KEYS
    want = sensitivity(make_params("paper", SMALL), mu=0.3).to_dict()
    assert d == want
    assert d["quantity"] == "growth_rate" and d["pair"] == ["disc", "pad_tilt"]


def test_pair_field_file_and_damping_params(capsys, tmp_path: Path) -> None:
    values = {**SMALL, "disc_damping_ratio": 0.01}
    params = make_params("paper", values)
    E = sample_cell_modulus(params, 400e6, 2e-3, np.random.default_rng(5))
    field = tmp_path / "field.npy"
    np.save(field, E)
    argv = ["sensitivity", "--params", str(_params_file(tmp_path, values)), "--mu", "0.2", "--field", str(field)]
    code, out, err = _run(capsys, *argv, "--pair", "pad_translation,disc", "--json")
    assert code == 0, err
    want = sensitivity(params, mu=0.2, modulus_pa=E, pair=("pad_translation", "disc")).to_dict()
    assert json.loads(out) == want
    assert want["pair"] == ["pad_translation", "disc"]


def test_damping_params_reach_analyse(capsys, tmp_path: Path) -> None:
    values = {**SMALL, "disc_damping_ratio": 0.01, "pad_damping_ratio": 0.02, "tilt_damping_ratio": 0.005}
    code, out, err = _run(capsys, "analyse", "--params", str(_params_file(tmp_path, values)), "--mu", "0.2", "--json")
    assert code == 0, err
    assert json.loads(out) == analyse(make_params("paper", values), mu=0.2).to_dict()
    assert json.loads(out) != analyse(make_params("paper", SMALL), mu=0.2).to_dict()


def test_text_output_names_the_pair_and_the_quantity(capsys, tmp_path: Path) -> None:
    path = _params_file(tmp_path, SMALL)
    code, out, _ = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.2")
    assert code == 0
    assert out.startswith("mu = 0.2: disc + pad_tilt not locked in, frequency gap Q = ")
    assert "leading third" in out and "trailing third" in out


def test_out_writes_a_png_and_a_csv_of_the_profile(capsys, tmp_path: Path) -> None:
    path = _params_file(tmp_path, SMALL)
    out_dir = tmp_path / "out" / "deeper"
    code, _, err = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.25", "--out", str(out_dir))
    assert code == 0, err
    png = (out_dir / "sensitivity.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 10_000
    with (out_dir / "sensitivity.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["column", "x_m", "active", "dq_de_per_pa"]
    params = make_params("paper", SMALL)
    want = sensitivity(params, mu=0.25)
    assert [int(r["column"]) for r in rows] == list(range(params.nx))
    np.testing.assert_allclose([float(r["x_m"]) for r in rows], params.column_x_m, rtol=1e-8)
    np.testing.assert_allclose([float(r["dq_de_per_pa"]) for r in rows], want.column_sensitivity_per_pa, rtol=1e-11)
    assert [r["active"] == "1" for r in rows] == list(want.active)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mu", "0.3", "--pair", "disc"], "pair: must be two different mode names"),
        (["--mu", "0.3", "--pair", "disc,brake"], "pair: must be two different mode names"),
        (["--mu", "-0.3"], "mu"),
        (["--mu", "nan"], "expected a finite number"),
        ([], "the following arguments are required: --mu"),
        (["--mu", "0.3", "--sigma-mpa", "100"], "a random field needs both --sigma-mpa and --patch-mm"),
    ],
)
def test_bad_input_is_a_one_line_error(capsys, tmp_path: Path, argv: list[str], message: str) -> None:
    path = _params_file(tmp_path, SMALL)
    code, out, err = _run(capsys, "sensitivity", "--params", str(path), *argv)
    assert code == 2 and out == ""
    assert err.startswith("squeal: error: ") and err.count("\n") == 1
    assert message in err


@pytest.mark.parametrize("value", [-0.1, 1.0, 2])
def test_bad_damping_ratio_in_params_is_a_one_line_error(capsys, tmp_path: Path, value: float) -> None:
    path = _params_file(tmp_path, {**SMALL, "tilt_damping_ratio": value})
    code, out, err = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.3")
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "tilt_damping_ratio" in err and "[0, 1)" in err


def test_unwritable_out_is_a_one_line_error(capsys, tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    path = _params_file(tmp_path, SMALL)
    code, out, err = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.3", "--out", str(blocker / "x"))
    assert code == 2 and out == ""
    assert err.startswith("squeal: error: --out") and err.count("\n") == 1


def test_out_without_matplotlib_names_the_plots_extra(capsys, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib now raises ImportError
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    path = _params_file(tmp_path, SMALL)
    code, out, err = _run(capsys, "sensitivity", "--params", str(path), "--mu", "0.3", "--out", str(tmp_path / "o"))
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "needs the plots extra" in err and "pip install 'squeal[plots]'" in err
