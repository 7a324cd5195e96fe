"""``squeal uq`` (spec section 16): JSON keys of each method, the report and its figures, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("openturns")
pytest.importorskip("SALib")

from squeal_model.cli import main

BASE = ["method", "quantity", "samples", "model_evaluations", "probability", "interval"]
MU = {"dist": "uniform", "low": 0.2, "high": 0.4}


def write(tmp_path: Path, spec: object, name: str = "spec.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(spec))
    return path


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_mc_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(tmp_path, {"preset": "paper", "inputs": {"mu": MU}})
    code, out, err = run(
        capsys, "uq", "--spec", str(spec), "--method", "mc", "--samples", "800", "--seed", "3", "--json"
    )
    assert code == 0, err
    d = json.loads(out)
    for key in BASE:
        assert key in d
    assert d["method"] == "mc" and d["samples"] == d["model_evaluations"] == 800
    assert d["interval"][0] <= d["probability"] <= d["interval"][1]


def test_a_smaller_spring_grid_in_params(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # params were floats: nx 30 became 30.0, which the parameters refuse (not a whole number)
    spec = write(tmp_path, {"params": {"nx": 30, "nz": 20}, "inputs": {"mu": MU}})
    code, out, err = run(capsys, "uq", "--spec", str(spec), "--samples", "20", "--seed", "1", "--json")
    assert code == 0, err
    assert json.loads(out)["model_evaluations"] == 20


def test_sobol_json_and_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(
        tmp_path,
        {
            "inputs": {"mu": MU, "support_stiffness_1_n_per_m": {"dist": "uniform", "low": 2.3e5, "high": 2.8e5}},
            "quantity": "max_growth_rate",
            "threshold": 1.0,
        },
    )
    out_dir = tmp_path / "report"
    code, out, err = run(
        capsys,
        "uq",
        "--spec",
        str(spec),
        "--method",
        "sobol",
        "--samples",
        "256",
        "--seed",
        "1",
        "--json",
        "--out",
        str(out_dir),
    )
    assert code == 0, err
    d = json.loads(out)
    assert d["model_evaluations"] == 256 * 4
    for kind in ("first", "total"):
        for name in ("mu", "support_stiffness_1_n_per_m"):
            assert set(d[kind][name]) == {"value", "low", "high"}
    for name in ("uq_convergence", "uq_sobol"):
        assert (out_dir / f"{name}.pdf").stat().st_size > 0
        png = (out_dir / f"{name}.png").read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        # pHYs chunk: 300 dpi = 11811 pixels per metre
        i = png.index(b"pHYs")
        assert int.from_bytes(png[i + 4 : i + 8], "big") == 11811
    report = (out_dir / "report.md").read_text()
    assert "Sobol' indices" in report and "uq_sobol.png" in report
    assert (out_dir / "samples.csv").read_text().splitlines()[0] == "mu,support_stiffness_1_n_per_m,max_growth_rate"


def test_pce_and_subset_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(tmp_path, {"inputs": {"mu": MU}})
    out_dir = tmp_path / "pce"
    code, out, err = run(
        capsys,
        "uq",
        "--spec",
        str(spec),
        "--method",
        "pce",
        "--samples",
        "200",
        "--seed",
        "1",
        "--json",
        "--out",
        str(out_dir),
    )
    assert code == 0, err
    d = json.loads(out)
    assert {"q2", "surrogate_probability"} <= set(d)
    assert (out_dir / "uq_surrogate.png").exists() and (out_dir / "uq_surrogate.pdf").exists()
    spec = write(tmp_path, {"inputs": {"mu": {"dist": "normal", "mean": 0.25, "std": 0.02}}}, "rare.json")
    code, out, err = run(
        capsys,
        "uq",
        "--spec",
        str(spec),
        "--method",
        "subset",
        "--samples",
        "200",
        "--seed",
        "1",
        "--json",
        "--out",
        str(tmp_path / "subset"),
    )
    assert code == 0, err
    d = json.loads(out)
    assert {"cov", "levels"} <= set(d) and d["levels"]
    assert d["interval"][0] <= d["probability"] <= d["interval"][1]
    assert "Subset simulation" in (tmp_path / "subset" / "report.md").read_text()


def test_text_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write(tmp_path, {"inputs": {"mu": MU}})
    code, out, _ = run(capsys, "uq", "--spec", str(spec), "--samples", "100", "--seed", "0")
    assert code == 0 and out.startswith("mc: P(unstable) = ")


@pytest.mark.parametrize(
    ("content", "words"),
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "expected a JSON object"),
        (json.dumps({"inputs": {"mu": {"dist": "uniform", "low": 0.4, "high": 0.2}}}), "low < high"),
        (json.dumps({"inputs": {"frixion": MU}}), "unknown uncertain input"),
        (json.dumps({"inputs": {"mu": MU}, "quantity": "peak_disc_velocity", "perturbation_m": -1}), "perturbation_m"),
    ],
)
def test_bad_specs_exit_2_with_a_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: str, words: str
) -> None:
    path = tmp_path / "bad.json"
    path.write_text(content)
    code, out, err = run(capsys, "uq", "--spec", str(path), "--samples", "10", "--seed", "0")
    assert code == 2 and out == ""
    assert err.startswith("squeal: error: ") and words in err and "Traceback" not in err


def test_missing_spec_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, "uq", "--spec", str(tmp_path / "nope.json"), "--samples", "10", "--seed", "0")
    assert code == 2 and "cannot read it" in err
