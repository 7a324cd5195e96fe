"""`squeal reproduce` on a reduced run: every figure, its data and the report."""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pytest

from squeal_model import InvalidParameterError, ModelParams, OutputError
from squeal_model.cli import main
from squeal_model.paper import reproduce
from squeal_model.paper.campaign import PATCH_GRID_MM, PATCH_SIGMAS_MPA, SIGMA_GRID_MPA, StudyCache, campaign_keys
from squeal_model.paper.figures import FIGURES
from squeal_model.paper.tables import STUDY_COLUMNS
from squeal_model.paper.targets import all_targets, dispersion_diagnostic

SAMPLES = 20
SEED = 5


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce") / "new" / "dir"
    report = reproduce(out, samples=SAMPLES, progress=False, seed=SEED)
    assert report == out / "report.md"
    return out


def _table(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open(encoding="utf-8", newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], rows[1:]


def _report_rows(report: str, section: str) -> list[list[str]]:
    body = report.split(f"## {section}\n", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in body.splitlines() if line.startswith("| ")]
    return [[cell.strip() for cell in line.strip("|").split(" | ")] for line in lines[1:]]


def test_every_figure_is_a_png(run: Path) -> None:
    for n in range(2, 11):
        data = (run / f"fig{n}.png").read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n"), n
        assert len(data) > 10_000, n
    assert set(FIGURES) == set(range(2, 11))


@pytest.mark.parametrize(
    ("name", "rows"),
    [
        ("fig5_unstable_vs_sigma.csv", len(SIGMA_GRID_MPA)),
        ("fig8_unstable_vs_patch.csv", len(PATCH_SIGMAS_MPA) * len(PATCH_GRID_MM)),
        ("fig10_unstable_vs_patch.csv", 2 * len(PATCH_SIGMAS_MPA) * len(PATCH_GRID_MM)),
    ],
)
def test_study_csv(run: Path, name: str, rows: int) -> None:
    header, body = _table(run / name)
    assert tuple(header) == STUDY_COLUMNS
    assert len(body) == rows
    data = np.array(body, dtype=float)
    col = {c: i for i, c in enumerate(header)}
    assert (data[:, col["samples"]] == SAMPLES).all()
    assert (data[:, col["seed"]] == SEED).all()
    frac = data[:, col["unstable_fraction"]]
    np.testing.assert_allclose(frac, data[:, col["unstable"]] / SAMPLES)
    assert (data[:, col["ci95_low"]] <= frac + 1e-12).all() and (frac <= data[:, col["ci95_high"]] + 1e-12).all()
    for k in (1, 2, 3):
        assert (data[:, col[f"mode{k}_min_hz"]] <= data[:, col[f"mode{k}_max_hz"]]).all()


def test_fig10_has_both_friction_coefficients(run: Path) -> None:
    _header, body = _table(run / "fig10_unstable_vs_patch.csv")
    assert {float(r[0]) for r in body} == {0.2, 0.6}


def test_sweep_csv(run: Path) -> None:
    header, body = _table(run / "fig3_modes.csv")
    assert header[:5] == ["mu", "unstable", "normal_force_n", "contact_length_mm", "max_pressure_mpa"]
    assert "mode3_pad_tilt" in header and "mode1_frequency_hz" in header
    mu = np.array([float(r[0]) for r in body])
    np.testing.assert_allclose(mu, np.round(np.arange(0.1, 1.0001, 0.01), 12))
    lock_header, lock = _table(run / "fig3_lock_in.csv")
    assert lock_header == ["mu_start", "mu_end", "modes", "open_start", "open_end"]
    assert any(float(r[0]) <= 0.3 <= float(r[1]) for r in lock)


def test_density_csv(run: Path) -> None:
    header, body = _table(run / "fig4_density.csv")
    assert header[0] == "e_mpa" and len(header) >= 4
    data = np.array(body, dtype=float)
    de = np.diff(data[:, 0])[0]
    np.testing.assert_allclose(data[:, 1:].sum(axis=0) * de, 1.0, rtol=2e-3)  # each density integrates to 1


def test_frequency_csv(run: Path) -> None:
    header, body = _table(run / "fig7_frequencies.csv")
    assert header[:4] == ["sigma_mpa", "patch_mm", "sample", "unstable"]
    assert len(body) == 3 * SAMPLES
    assert {float(r[0]) for r in body} == {50.0, 500.0, 1000.0}


def test_pressure_map_csvs(run: Path, paper: ModelParams) -> None:
    names = ["fig2_pressure.csv"]
    names += [f"fig6_pressure_sigma_{s}mpa.csv" for s in ("10", "500", "1000")]
    names += [f"fig9_pressure_patch_{p}mm.csv" for p in ("2", "0.2", "0.005")]
    for name in names:
        p = np.loadtxt(run / name, delimiter=",", comments="#")
        assert p.shape == (paper.nz, paper.nx), name
        assert (p >= 0).all() and p.max() > 0.1, name  # MPa
    homogeneous = np.loadtxt(run / "fig2_pressure.csv", delimiter=",", comments="#")
    assert np.argmax(homogeneous.max(axis=0)) == 0  # leading edge


def test_every_listed_file_exists(run: Path) -> None:
    rows = _report_rows((run / "report.md").read_text(encoding="utf-8"), "Files")
    assert [int(r[0]) for r in rows] == list(range(2, 11))
    for r in rows:
        for name in r[2].split(", "):
            assert (run / name.strip("`")).is_file(), name


def test_report_has_one_row_per_target(run: Path, paper: ModelParams) -> None:
    report = (run / "report.md").read_text(encoding="utf-8")
    rows = _report_rows(report, "Targets (spec section 8)")
    cache = StudyCache(paper, samples=SAMPLES, seed=SEED)
    cache.compute(campaign_keys())
    expected = all_targets(paper, studies=cache)
    assert [r[1] for r in rows] == [t.name.replace("|", "\\|") for t in expected]
    assert [r[6] for r in rows] == ["pass" if t.passed else "**FAIL**" for t in expected]
    # the deviation from the paper's value stands beside pass/fail (spec section 9)
    assert [r[4] for r in rows] == [t.deviation for t in expected]
    fraction = next(r for r in rows if r[1].endswith("sigma = 1000 MPa: unstable fraction"))
    assert fraction[4].endswith(" %)") and "points" in fraction[4]
    assert f"{sum(t.passed for t in expected)} of {len(expected)} targets" in report
    assert f"samples per study point: {SAMPLES}" in report
    assert f"seed {SEED}" in report
    timing = _report_rows(report, "Timing")
    assert [r[0] for r in timing][-2:] == ["total", "CPU time (user + system, with workers)"]
    assert all(float(r[1]) > 0 for r in timing[-2:])


def test_report_shows_the_dispersion_diagnostic(run: Path, paper: ModelParams) -> None:
    report = (run / "report.md").read_text(encoding="utf-8")
    rows = _report_rows(report, "Frequency dispersion against the paper's (diagnostic, not a target)")
    cache = StudyCache(paper, samples=SAMPLES, seed=SEED)
    expected = dispersion_diagnostic(paper, studies=cache)
    assert [(float(r[0]), float(r[1])) for r in rows] == [(e.sigma_mpa, e.patch_mm) for e in expected]
    for r, e in zip(rows, expected, strict=True):
        assert r[2:5] == [f"{lo:.0f}–{hi:.0f}" for lo, hi in e.ranges_hz]
        assert float(r[5]) == pytest.approx(e.translation_width_ratio, abs=0.005)


def test_bad_output_directory(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    with pytest.raises(OutputError, match="cannot create the output directory"):
        reproduce(blocker / "sub", samples=1, progress=False)


def test_cli_reports_bad_output_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["reproduce", "--out", str(blocker), "--samples", "1", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("squeal: error: cannot create the output directory")
    assert "Traceback" not in err


def test_bad_sample_count(tmp_path: Path) -> None:
    with pytest.raises(InvalidParameterError, match="n_samples"):
        reproduce(tmp_path, samples=0, progress=False)


def test_a_file_that_cannot_be_written_is_an_output_error(tmp_path: Path) -> None:
    (tmp_path / "fig2_pressure.csv").mkdir()  # a directory where a file must go
    with pytest.raises(OutputError, match=r"cannot write '.*fig2_pressure\.csv': Is a directory"):
        reproduce(tmp_path, samples=1, progress=False)


def test_every_figure_is_a_300_dpi_png_and_a_pdf(run: Path) -> None:
    import struct

    for n in FIGURES:
        png, pdf = run / f"fig{n}.png", run / f"fig{n}.pdf"
        assert pdf.read_bytes()[:5] == b"%PDF-", pdf
        data = png.read_bytes()
        width = struct.unpack(">I", data[16:20])[0]
        # at least a single journal column (85 mm) at 300 dpi, allowing for tight cropping
        assert width >= 0.9 * 85 / 25.4 * 300, (png, width)
        chunk = data.index(b"pHYs")
        ppm = struct.unpack(">I", data[chunk + 4 : chunk + 8])[0]
        assert round(ppm * 0.0254) == 300, (png, ppm)


def test_figure_jobs_shared_between_two_processes_each_run_once(tmp_path: Path) -> None:
    """The two drawing processes take every job exactly once; a job's OSError is an OutputError."""
    from squeal_model.paper.run import _draw_all

    def job(n: int):  # type: ignore[no-untyped-def]
        def run():  # type: ignore[no-untyped-def]
            path = tmp_path / f"job{n}.txt"
            with path.open("a", encoding="utf-8") as fh:
                fh.write(f"{os.getpid()}\n")
            return (n, f"job {n}", [path.name])

        return run

    done = _draw_all([job(n) for n in range(9)], tmp_path)
    assert sorted(done) == [(n, f"job {n}", [f"job{n}.txt"]) for n in range(9)]
    assert all(len((tmp_path / f"job{n}.txt").read_text().splitlines()) == 1 for n in range(9))

    def failing():  # type: ignore[no-untyped-def]
        raise IsADirectoryError(21, "Is a directory", str(tmp_path / "x.csv"))

    for jobs in ([failing, job(10)], [job(11), failing]):
        with pytest.raises(OutputError, match=r"cannot write '.*x\.csv': Is a directory"):
            _draw_all(jobs, tmp_path)
