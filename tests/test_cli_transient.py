"""``squeal transient`` (issue 24): its JSON keys, the time series and figure of --out, and its errors."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from squeal_model import make_params, transient
from squeal_model.cli import TIMESERIES_HEADER, main

KEYS = [
    "growth_rate_fit_per_s",
    "cea_growth_rate_per_s",
    "first_peak_disc_displacement_m",
    "first_peak_time_s",
    "peak_disc_velocity_m_per_s",
    "rms_disc_velocity_m_per_s",
    "min_contact_columns",
    "equilibrium_contact_columns",
    "separated",
    "dominant_frequency_hz",
    "duration_s",
]


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_has_the_summary_of_the_library(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "transient", "--mu", "0.3", "--duration-ms", "5", "--json")
    assert code == 0, err
    d = json.loads(out)
    for key in KEYS:
        assert key in d
    r = transient(make_params("paper"), mu=0.3, duration_s=0.005)
    assert d == json.loads(json.dumps(r.summary()))
    assert d["duration_s"] == pytest.approx(0.005)


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run(capsys, "transient", "--mu", "0.25", "--duration-ms", "2")
    assert code == 0
    assert "first peak" in out and "modes' largest growth rate" in out


def test_out_writes_the_series_and_the_figure(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code, out, err = run(
        capsys,
        "transient",
        "--mu",
        "0.3",
        "--duration-ms",
        "3",
        "--output-rate-hz",
        "50000",
        "--sigma-mpa",
        "500",
        "--patch-mm",
        "1.5",
        "--seed",
        "3",
        "--out",
        str(tmp_path / "run"),
        "--json",
    )
    assert code == 0, err
    csv = tmp_path / "run" / "timeseries.csv"
    lines = csv.read_text().splitlines()
    assert lines[0] == TIMESERIES_HEADER
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    assert data.shape == (151, 9)
    params = make_params("paper")
    from squeal_model import PatchField

    E = PatchField(sigma_pa=500e6, patch_m=1.5e-3, seed=3).modulus(params)
    r = transient(params, mu=0.3, duration_s=0.003, output_rate_hz=50000, modulus_pa=E, name_branch=False)
    # 17 significant digits: the file gives back the library's numbers (far below 1e-9 relative)
    expect = np.column_stack([r.t_s, r.q, r.q_dot, r.normal_force_n, r.contact_columns])
    np.testing.assert_allclose(data, expect, rtol=1e-12, atol=0)
    for name in ("transient.png", "transient.pdf"):
        assert (tmp_path / "run" / name).stat().st_size > 1000
    from PIL import Image

    with Image.open(tmp_path / "run" / "transient.png") as im:
        assert round(im.info["dpi"][0]) == 300
    assert json.loads(out)["duration_s"] == pytest.approx(0.003)


def test_ramps_are_read_in_ms(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = run(capsys, "transient", "--mu", "0.25", "--mu-ramp", "2:0.26", "--duration-ms", "3", "--json")
    assert code == 0, err
    r = transient(make_params("paper"), mu=0.25, mu_ramp=[(0.002, 0.26)], duration_s=0.003)
    assert json.loads(out)["first_peak_disc_displacement_m"] == pytest.approx(r.first_peak_disc_displacement_m)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--mu", "0.3", "--duration-ms", "0"], "duration"),
        (["--mu", "0.3", "--duration-ms", "-5"], "duration"),
        (["--mu", "0.3", "--duration-ms", "20000"], "duration"),
        (["--mu", "0.3", "--duration-ms", "nan"], "finite"),
        (["--mu", "0.3", "--duration-ms", "5", "--mu-ramp", "3:0.3,2:0.31"], "increase"),
        (["--mu", "0.3", "--duration-ms", "5", "--mu-ramp", "3:-0.3"], "mu"),
        (["--mu", "0.3", "--duration-ms", "5", "--mu-ramp", "3"], "T:VALUE"),
        (["--mu", "0.3", "--duration-ms", "5", "--mu-ramp", "3:x"], "numbers"),
        (["--mu", "0.3", "--duration-ms", "5", "--support-displacement-ramp", "1:inf"], "finite"),
        (["--mu", "0.3", "--duration-ms", "5", "--perturbation-m=-1e-3"], "opens every column"),
        (["--mu", "0.3", "--duration-ms", "5", "--perturbation-m", "inf"], "finite"),
        (["--mu", "-1", "--duration-ms", "5"], "mu"),
        (["--duration-ms", "5"], "--mu"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    code, out, err = run(capsys, "transient", *argv)
    assert code == 2
    assert out == ""
    assert err.startswith("squeal: error:") and err.count("\n") == 1
    assert needle in err


def test_out_without_matplotlib_names_the_plots_extra(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    code, _, err = run(capsys, "transient", "--mu", "0.3", "--duration-ms", "1", "--out", str(tmp_path / "x"))
    assert code == 2 and "pip install 'squeal[plots]'" in err
    assert not (tmp_path / "x").exists()


def test_unwritable_out_is_a_clear_error(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, "transient", "--mu", "0.3", "--duration-ms", "1", "--out", str(blocker / "sub"))
    assert code == 2 and "cannot create the directory" in err


def test_field_file_and_correlated_fields(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    params = make_params("paper")
    E = np.full((params.nz, params.nx), params.young_modulus_pa)
    E[:, -30:] *= 0.5  # a softer trailing zone
    path = tmp_path / "field.npy"
    np.save(path, E)
    code, out, err = run(capsys, "transient", "--mu", "0.3", "--duration-ms", "2", "--field", str(path), "--json")
    assert code == 0, err
    r = transient(params, mu=0.3, duration_s=0.002, modulus_pa=E)
    assert json.loads(out) == json.loads(json.dumps(r.summary()))
    code, out, err = run(
        capsys,
        "transient",
        "--mu",
        "0.3",
        "--duration-ms",
        "2",
        "--sigma-mpa",
        "300",
        "--kernel",
        "squared-exponential",
        "--correlation-mm",
        "3",
        "--json",
    )
    assert code == 0, err
    assert json.loads(out)["equilibrium_contact_columns"] > 0
    code, _, err = run(capsys, "transient", "--mu", "0.3", "--duration-ms", "2", "--field", str(tmp_path / "no.npy"))
    assert code == 2 and err.startswith("squeal: error:")
