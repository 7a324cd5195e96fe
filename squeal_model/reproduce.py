"""Reproduce the paper: figures 2–10 (spec section 9), their data and a report of the targets.

:func:`reproduce` runs the whole campaign (about 330 Monte-Carlo study points,
a friction sweep and a few single-sample pressure maps), writes one PNG and the
CSV data behind it per figure, and ``report.md`` with every target of spec
section 8 (:mod:`squeal_model.targets`), evaluated on the same results. Like
:mod:`squeal_model.cli` it is an edge of the core: it writes files, but prints
nothing except the optional progress bar on stderr.

Figures are drawn with matplotlib's Agg canvas on :class:`matplotlib.figure.Figure`
objects (no pyplot, no global backend switch), one figure per file.
"""

from __future__ import annotations

import datetime as _dt
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from . import __version__
from .errors import InvalidParameterError
from .fields import truncated_normal_pdf
from .modes import DEFAULT_INSTABILITY_TOLERANCE
from .params import ModelParams, make_params
from .results import Analysis, StudyResult, Sweep
from .targets import (
    DEFAULT_SEED,
    MAP_SAMPLES,
    PATCH_GRID_MM,
    PATCH_SIGMAS_MPA,
    REFERENCE_MU,
    SIGMA_GRID_MPA,
    SIGMA_SWEEP_PATCH_MM,
    StudyCache,
    StudyKey,
    TargetResult,
    all_targets,
    campaign_keys,
    dispersion_diagnostic,
    homogeneous_analysis,
    homogeneous_sweep,
    patch_sweep_keys,
    pressure_map,
    sigma_sweep_keys,
)

__all__ = ["FIGURES", "STUDY_COLUMNS", "reproduce"]

#: Figure number -> what it shows (spec section 9).
FIGURES: dict[int, str] = {
    2: "pressure map, homogeneous pad, mu = 0.3",
    3: "frequencies and growth rates vs mu (0.1 to 1), homogeneous pad",
    4: "truncated Gaussian density of the patch modulus for several sigma",
    5: "unstable fraction vs sigma (1 to 1000 MPa), patch 1.5 mm, mu = 0.3",
    6: "pressure maps for sigma = 10, 500, 1000 MPa (patch 1.5 mm, mu = 0.3)",
    7: "frequency dispersion over the samples for sigma = 50, 500, 1000 MPa (patch 1.5 mm, mu = 0.3)",
    8: "unstable fraction vs patch size (1 µm to 5 mm) for sigma = 3 ... 1000 MPa, mu = 0.3",
    9: "pressure maps, sigma = 1000 MPa, patches 2, 0.2, 0.005 mm (mu = 0.3)",
    10: "unstable fraction vs patch size for mu = 0.2 and mu = 0.6",
}

#: Columns of the study CSV files (figures 5, 8, 10).
STUDY_COLUMNS: tuple[str, ...] = (
    "mu",
    "sigma_mpa",
    "patch_mm",
    "samples",
    "seed",
    "unstable",
    "unstable_fraction",
    "ci95_low",
    "ci95_high",
    *(f"mode{k}_{s}_hz" for k in (1, 2, 3) for s in ("min", "mean", "max")),
)

_FIG6_SIGMAS_MPA = (10.0, 500.0, 1000.0)
_FIG7_SIGMAS_MPA = (50.0, 500.0, 1000.0)
_FIG9_PATCHES_MM = (2.0, 0.2, 0.005)
_FIG4_SIGMAS_MPA = (50.0, 100.0, 300.0, 500.0, 700.0, 1000.0)
_DPI = 100


@dataclass(frozen=True, slots=True)
class _Map:
    label: str
    sigma_mpa: float
    patch_mm: float
    analysis: Analysis


# -- files -------------------------------------------------------------------------------


def _save(fig: Figure, path: Path) -> None:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=_DPI)


def _write_csv(path: Path, columns: Sequence[str], rows: np.ndarray | list[list[object]]) -> None:
    lines = [",".join(columns)]
    lines += [",".join(_fmt(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _fmt(v: object) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.10g}"
    text = str(v)
    return f'"{text}"' if "," in text else text


def _write_map_csv(path: Path, params: ModelParams, m: _Map) -> None:
    header = (
        f"# pressure (MPa), {m.label}, mu = {m.analysis.mu:g}\n"
        f"# {params.nz} rows along z (row 0 at z = 0), {params.nx} columns along x (column 0 at the leading edge);"
        f" cells {params.dx_m * 1e3:g} x {params.dz_m * 1e3:g} mm\n"
    )
    with path.open("w", encoding="utf-8") as fh:
        fh.write(header)
        np.savetxt(fh, m.analysis.equilibrium.pressure_pa / 1e6, fmt="%.6g", delimiter=",")


def _study_rows(cache: StudyCache, keys: Sequence[StudyKey]) -> list[list[object]]:
    rows: list[list[object]] = []
    for key, r in zip(keys, cache.results(keys), strict=True):
        stats = [v for m in r.modes for v in (m.min, m.mean, m.max)]
        rows.append([*key, r.samples, cache.seed, r.unstable, r.unstable_fraction, *r.ci95, *stats])
    return rows


# -- figures -----------------------------------------------------------------------------


_MAP_WIDTH_IN = 6.0
_MAP_PANEL_IN = 2.95
_MAP_MARGINS_IN = (0.55, 0.55)


def _map_figure(n: int) -> Figure:
    """An empty figure sized for ``n`` stacked pressure maps of the pad."""
    return Figure(figsize=(_MAP_WIDTH_IN, sum(_MAP_MARGINS_IN) + n * _MAP_PANEL_IN))


def _pressure_axes(fig: Figure, params: ModelParams, maps: Sequence[_Map], title: str) -> None:
    height = fig.get_figheight()
    top, bottom = 1.0 - _MAP_MARGINS_IN[0] / height, _MAP_MARGINS_IN[1] / height
    axes = fig.subplots(len(maps), 1, sharex=True, squeeze=False)[:, 0]
    fig.subplots_adjust(left=0.12, right=0.84, bottom=bottom, top=top, hspace=0.3)
    cax = fig.add_axes((0.87, bottom, 0.03, top - bottom))
    vmax = max(m.analysis.equilibrium.max_pressure_pa for m in maps) / 1e6
    extent = (0.0, params.pad_length_m * 1e3, 0.0, params.pad_width_m * 1e3)
    for ax, m in zip(axes, maps, strict=True):
        p = m.analysis.equilibrium.pressure_pa / 1e6
        image = ax.imshow(
            p, origin="lower", extent=extent, vmin=0.0, vmax=vmax, cmap="viridis", interpolation="nearest"
        )
        ax.set_title(f"{m.label}: max {p.max():.2f} MPa", fontsize=9)
        ax.set_ylabel("z (mm)")
    axes[-1].set_xlabel("x from the leading edge (mm); sliding towards +x")
    fig.colorbar(image, cax=cax, label="contact pressure (MPa)")
    fig.suptitle(title)


def _fig2(path: Path, params: ModelParams, m: _Map) -> None:
    fig = _map_figure(1)
    _pressure_axes(fig, params, [m], "Fig. 2 — pressure, homogeneous pad, µ = 0.3")
    _save(fig, path)


def _fig3(path: Path, s: Sweep) -> None:
    mu = np.array([p.mu for p in s.points])
    f = np.array([[m.frequency_hz for m in p.modes] for p in s.points])
    g = np.array([[m.growth_rate_per_s for m in p.modes] for p in s.points])
    fig = Figure(figsize=(7.0, 6.0))
    ax_f, ax_g = fig.subplots(2, 1, sharex=True)
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.09, top=0.93, hspace=0.08)
    colors = ("tab:orange", "tab:blue", "tab:red")
    for k in range(3):
        ax_f.plot(mu, f[:, k] / 1e3, ".-", ms=3, lw=1, color=colors[k], label=f"mode {k + 1}")
        ax_g.plot(mu, g[:, k], ".-", ms=3, lw=1, color=colors[k], label=f"mode {k + 1}")
    for i, w in enumerate(s.lock_in):
        for ax in (ax_f, ax_g):
            ax.axvspan(w.mu_start, w.mu_end, color="0.85", label="lock-in" if i == 0 else None)
    ax_f.plot([REFERENCE_MU] * 2, [7.714, 4.326], "kx", ms=8, label="paper, µ = 0.3")
    ax_f.set_ylabel("frequency (kHz)")
    ax_f.legend(fontsize=8, ncol=2)
    ax_g.axhline(0.0, color="0.5", lw=0.8)
    ax_g.set_ylabel("growth rate Re(s) (1/s)")
    ax_g.set_xlabel("friction coefficient µ (–)")
    ax_g.legend(fontsize=8)
    fig.suptitle("Fig. 3 — modes of the homogeneous pad vs µ (sorted by frequency)")
    _save(fig, path)


def _fig4_data(params: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    e0 = params.young_modulus_pa
    e = np.linspace(0.0, 2 * e0, 3001)
    pdf = np.stack([truncated_normal_pdf(e, e0, s * 1e6) * 1e6 for s in _FIG4_SIGMAS_MPA], axis=1)
    return e / 1e6, pdf


def _fig4(path: Path, e_mpa: np.ndarray, pdf: np.ndarray) -> None:
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.12, top=0.92)
    for k, s in enumerate(_FIG4_SIGMAS_MPA):
        ax.plot(e_mpa, pdf[:, k], lw=1.2, label=f"σ = {s:g} MPa")
    ax.set_yscale("log")
    ax.set_ylim(1e-5, None)
    ax.set_xlabel("patch Young modulus E (MPa)")
    ax.set_ylabel("probability density (1/MPa)")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4 — N(3000 MPa, σ²) truncated to ±3σ")
    _save(fig, path)


def _fraction_plot(ax: Axes, x: np.ndarray, results: Sequence[StudyResult], *, label: str) -> None:
    frac = np.array([r.unstable_fraction for r in results]) * 100
    lo = np.array([r.ci95[0] for r in results]) * 100
    hi = np.array([r.ci95[1] for r in results]) * 100
    yerr = (np.clip(frac - lo, 0.0, None), np.clip(hi - frac, 0.0, None))
    ax.errorbar(x, frac, yerr=yerr, fmt=".-", ms=4, lw=1, capsize=2, label=label)


def _fig5(path: Path, cache: StudyCache) -> None:
    keys = sigma_sweep_keys()
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.12, top=0.92)
    _fraction_plot(ax, np.array([k[1] for k in keys]), cache.results(keys), label="this model (95 % CI)")
    ax.plot([1000.0], [30.0], "kx", ms=8, label="paper: 30 % at 1000 MPa")
    ax.axvline(60.0, color="0.6", ls="--", lw=0.8, label="paper: stable cases from ~60 MPa")
    ax.set_xscale("log")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("standard deviation σ (MPa)")
    ax.set_ylabel("unstable samples (%)")
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 5 — patch {SIGMA_SWEEP_PATCH_MM:g} mm, µ = 0.3, {cache.samples} samples per point")
    _save(fig, path)


def _fig6_9(path: Path, params: ModelParams, maps: Sequence[_Map], title: str) -> None:
    fig = _map_figure(len(maps))
    _pressure_axes(fig, params, maps, title)
    _save(fig, path)


def _fig7(path: Path, cache: StudyCache, reference: Analysis) -> None:
    ref = [m.frequency_hz for m in reference.modes]
    fig = Figure(figsize=(10.0, 6.0))
    axes = fig.subplots(2, len(_FIG7_SIGMAS_MPA), sharey="row")
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.09, top=0.9, wspace=0.08, hspace=0.2)
    for c, s in enumerate(_FIG7_SIGMAS_MPA):
        r = cache.result(REFERENCE_MU, s, SIGMA_SWEEP_PATCH_MM)
        idx = np.arange(r.samples)
        u = r.unstable_mask
        top, bottom = axes[0, c], axes[1, c]
        top.plot(idx[u], r.frequency_hz[u, 2], ".", ms=2, color="tab:red", label="unstable sample")
        top.plot(idx[~u], r.frequency_hz[~u, 2], ".", ms=2, color="tab:blue", label="stable sample")
        top.axhline(ref[2], color="k", lw=0.8, label="homogeneous")
        for k, marker in ((0, "v"), (1, "^")):
            bottom.plot(idx[u], r.frequency_hz[u, k], marker, ms=2, color="tab:red", label=f"mode {k + 1}, unstable")
            bottom.plot(idx[~u], r.frequency_hz[~u, k], marker, ms=2, color="tab:blue", label=f"mode {k + 1}, stable")
        bottom.axhline(ref[0], color="k", lw=0.8, label="homogeneous")
        top.set_title(f"σ = {s:g} MPa: {100 * r.unstable_fraction:.1f} % unstable", fontsize=9)
        bottom.set_xlabel("sample")
    axes[0, 0].set_ylabel("mode 3 (pad translation) (Hz)")
    axes[1, 0].set_ylabel("modes 1, 2 (tilt, disc) (Hz)")
    axes[0, -1].legend(fontsize=7, markerscale=3)
    axes[1, -1].legend(fontsize=7, markerscale=3)
    fig.suptitle(f"Fig. 7 — frequencies of each sample, patch {SIGMA_SWEEP_PATCH_MM:g} mm, µ = 0.3")
    _save(fig, path)


def _patch_panel(ax: Axes, cache: StudyCache, mu: float) -> None:
    keys = patch_sweep_keys(mu)
    results = cache.results(keys)
    n = len(PATCH_GRID_MM)
    for i, s in enumerate(PATCH_SIGMAS_MPA):
        _fraction_plot(ax, np.array(PATCH_GRID_MM), results[i * n : (i + 1) * n], label=f"σ = {s:g} MPa")
    ax.set_xscale("log")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("patch edge (mm)")
    ax.set_ylabel("unstable samples (%)")
    ax.set_title(f"µ = {mu:g}", fontsize=10)


def _fig8(path: Path, cache: StudyCache) -> None:
    fig = Figure(figsize=(7.0, 4.6))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.87)
    _patch_panel(ax, cache, REFERENCE_MU)
    ax.legend(fontsize=8, ncol=2)
    fig.suptitle(f"Fig. 8 — unstable samples vs patch size, {cache.samples} samples per point")
    _save(fig, path)


def _fig10(path: Path, cache: StudyCache) -> None:
    fig = Figure(figsize=(11.0, 4.6))
    axes = fig.subplots(1, 2, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.11, top=0.87, wspace=0.05)
    for ax, mu in zip(axes, (0.2, 0.6), strict=True):
        _patch_panel(ax, cache, mu)
    axes[1].set_ylabel("")
    axes[0].legend(fontsize=8, ncol=2)
    fig.suptitle(f"Fig. 10 — unstable samples vs patch size, {cache.samples} samples per point")
    _save(fig, path)


# -- report ------------------------------------------------------------------------------


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def _dispersion_section(params: ModelParams, cache: StudyCache) -> list[str]:
    """The frequency ranges at half the contact-stiffness spread (a diagnostic, not a target)."""
    rows = dispersion_diagnostic(params, studies=cache)
    out = [
        "",
        "## Frequency dispersion against the paper's (diagnostic, not a target)",
        "",
        "The paper's ranges at sigma = 1000 MPa, patch 1.5 mm are 4035–4387 Hz (tilt), 4286–4387 Hz (disc) and "
        "7568–7830 Hz (pad translation). The pad translation follows the total contact stiffness, so the width "
        "of its range measures how much that stiffness spreads (its standard deviation scales as sigma × patch "
        "edge). See docs/calibration.md.",
        "",
        "| sigma (MPa) | patch (mm) | tilt (Hz) | disc (Hz) | pad translation (Hz) | translation width / paper's "
        "| worst end vs paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ranges = " | ".join(f"{lo:.0f}–{hi:.0f}" for lo, hi in r.ranges_hz)
        out.append(
            f"| {r.sigma_mpa:g} | {r.patch_mm:g} | {ranges} | {r.translation_width_ratio:.2f} | "
            f"{r.worst_end_pct:.1f} % |"
        )
    return out


def _report(
    *,
    params: ModelParams,
    preset: str | None,
    cache: StudyCache,
    targets: Sequence[TargetResult],
    timing: dict[str, float],
    files: Sequence[tuple[int, str, list[str]]],
    sweep_result: Sweep,
) -> str:
    passed = sum(t.passed for t in targets)
    lines = [
        "# Reproduction of Magnier, Brunel & Dufrénoy (2014)",
        "",
        f"Made by `squeal reproduce` (squeal {__version__}) on {_dt.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}.",
        "",
        f"**{passed} of {len(targets)} targets of spec section 8 pass.**",
        "",
        "## Targets (spec section 8)",
        "",
        "| # | target | paper | ours | acceptance | result |",
        "|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(targets, start=1):
        result = "pass" if t.passed else "**FAIL**"
        lines.append(f"| {i} | {_md(t.name)} | {_md(t.paper)} | {_md(t.ours)} | {_md(t.acceptance)} | {result} |")
    windows = ", ".join(f"{w.mu_start:.4f}–{w.mu_end:.4f} ({' + '.join(w.modes)})" for w in sweep_result.lock_in)
    lines += _dispersion_section(params, cache)
    lines += [
        "",
        "## Run",
        "",
        f"- parameters: {'preset `' + preset + '`' if preset else 'custom'} (values below)",
        f"- samples per study point: {cache.samples}; study points: {len(cache)}; "
        f"samples in total: {len(cache) * cache.samples}",
        f"- seed: every study point uses seed {cache.seed} (common random numbers across the grid); "
        f"pressure maps use `default_rng(SeedSequence(seed))` with seed {cache.seed} for the figure maps and "
        f"seeds {cache.seed}–{cache.seed + MAP_SAMPLES - 1} for the local-pressure target "
        f"(`squeal analyse --sigma-mpa S --patch-mm P --seed {cache.seed}` shows the same map)",
        f"- instability tolerance: growth rate > {cache.tolerance:g} |s|",
        f"- workers: {cache.workers}",
        f"- figure 5 grid: sigma = {', '.join(f'{s:g}' for s in SIGMA_GRID_MPA)} MPa at patch "
        f"{SIGMA_SWEEP_PATCH_MM:g} mm, mu = {REFERENCE_MU:g}",
        f"- figures 8 and 10 grid: patch = {', '.join(f'{p:g}' for p in PATCH_GRID_MM)} mm for sigma = "
        f"{', '.join(f'{s:g}' for s in PATCH_SIGMAS_MPA)} MPa at mu = 0.3, 0.2, 0.6",
        f"- figure 3 sweep: mu = 0.1 to 1 step 0.01; lock-in windows: {windows or 'none'}",
        f"- machine: {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}",
        "",
        "## Timing",
        "",
        "| phase | seconds |",
        "|---|---|",
        *(f"| {name} | {seconds:.2f} |" for name, seconds in timing.items()),
        "",
        "Wall-clock seconds; the CPU row is the processor time of this process and its workers "
        "(less sensitive than wall time to other load on the machine).",
        "",
        "## Files",
        "",
        "| figure | content | files |",
        "|---|---|---|",
        *(f"| {n} | {_md(what)} | {', '.join(f'`{f}`' for f in names)} |" for n, what, names in files),
        "",
        "## Model parameters (SI units)",
        "",
        "| name | value |",
        "|---|---|",
        *(f"| `{k}` | {v:.6g} |" for k, v in params.to_dict().items()),
        "",
    ]
    return "\n".join(lines)


# -- the campaign ------------------------------------------------------------------------


def reproduce(
    out: str | os.PathLike[str],
    *,
    samples: int = 1000,
    workers: int = 1,
    progress: bool = True,
    params: ModelParams | None = None,
    seed: int = DEFAULT_SEED,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
) -> Path:
    """Make figures 2–10 of the paper with their data and a report of the section-8 targets.

    Parameters
    ----------
    out
        Output directory (created if needed; existing files of the same names are replaced).
    samples
        Samples per Monte-Carlo study point (the paper: 1000).
    workers
        Processes over which the study points are spread; does not change any result.
    progress
        Show a progress bar over the study points on stderr.
    params
        Model parameters; the ``paper`` preset when ``None``.
    seed
        Seed of every study point and first seed of the pressure maps.
    tolerance
        Instability tolerance of spec section 4.

    Returns
    -------
    pathlib.Path
        ``out / "report.md"``.

    Raises
    ------
    InvalidParameterError
        A bad argument, or the output directory cannot be created or written.
    """
    t_start = time.perf_counter()
    cpu0 = os.times()
    cpu_start = cpu0.user + cpu0.system + cpu0.children_user + cpu0.children_system
    preset = "paper" if params is None else None
    params = make_params("paper") if params is None else params
    out_dir = Path(out)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidParameterError("out", f"cannot create the output directory {str(out_dir)!r}: {exc}") from None
    if not os.access(out_dir, os.W_OK):
        raise InvalidParameterError("out", f"the output directory {str(out_dir)!r} is not writable")
    cache = StudyCache(params, samples=samples, seed=seed, tolerance=tolerance, workers=workers)
    timing: dict[str, float] = {}

    t = time.perf_counter()
    keys = campaign_keys()
    from tqdm import tqdm

    with tqdm(
        total=len(keys), desc="study points", unit="point", file=sys.stderr, leave=False, disable=not progress
    ) as bar:

        def advance(done: int, total: int) -> None:
            bar.update(done - bar.n)

        cache.compute(keys, progress=advance)
    timing[f"Monte-Carlo studies ({len(cache)} points x {samples} samples)"] = time.perf_counter() - t

    t = time.perf_counter()
    reference = homogeneous_analysis(params)
    sweep_result = homogeneous_sweep(params)
    map2 = _Map("homogeneous", 0.0, 0.0, reference)
    maps6 = [
        _Map(f"σ = {s:g} MPa, patch {SIGMA_SWEEP_PATCH_MM:g} mm, seed {seed}", s, SIGMA_SWEEP_PATCH_MM, a)
        for s in _FIG6_SIGMAS_MPA
        for a in [pressure_map(params, s, SIGMA_SWEEP_PATCH_MM, seed)]
    ]
    maps9 = [
        _Map(f"σ = 1000 MPa, patch {p:g} mm, seed {seed}", 1000.0, p, a)
        for p in _FIG9_PATCHES_MM
        for a in [pressure_map(params, 1000.0, p, seed)]
    ]
    timing["homogeneous sweep and pressure maps"] = time.perf_counter() - t

    t = time.perf_counter()
    targets = all_targets(params, studies=cache, analysis=reference, sweep_result=sweep_result, seed=seed)
    timing["targets (reusing the studies; 35 more pressure maps)"] = time.perf_counter() - t

    t = time.perf_counter()
    files: list[tuple[int, str, list[str]]] = []
    try:
        _fig2(out_dir / "fig2.png", params, map2)
        _write_map_csv(out_dir / "fig2_pressure.csv", params, map2)
        files.append((2, FIGURES[2], ["fig2.png", "fig2_pressure.csv"]))

        _fig3(out_dir / "fig3.png", sweep_result)
        _write_csv(out_dir / "fig3_modes.csv", _SWEEP_COLUMNS, _sweep_rows(sweep_result))
        _write_csv(
            out_dir / "fig3_lock_in.csv",
            ("mu_start", "mu_end", "modes", "open_start", "open_end"),
            [[w.mu_start, w.mu_end, "+".join(w.modes), w.open_start, w.open_end] for w in sweep_result.lock_in],
        )
        files.append((3, FIGURES[3], ["fig3.png", "fig3_modes.csv", "fig3_lock_in.csv"]))

        e_mpa, pdf = _fig4_data(params)
        _fig4(out_dir / "fig4.png", e_mpa, pdf)
        _write_csv(
            out_dir / "fig4_density.csv",
            ("e_mpa", *(f"pdf_sigma_{s:g}mpa_per_mpa" for s in _FIG4_SIGMAS_MPA)),
            np.column_stack([e_mpa, pdf]).tolist(),
        )
        files.append((4, FIGURES[4], ["fig4.png", "fig4_density.csv"]))

        _fig5(out_dir / "fig5.png", cache)
        _write_csv(out_dir / "fig5_unstable_vs_sigma.csv", STUDY_COLUMNS, _study_rows(cache, sigma_sweep_keys()))
        files.append((5, FIGURES[5], ["fig5.png", "fig5_unstable_vs_sigma.csv"]))

        _fig6_9(out_dir / "fig6.png", params, maps6, "Fig. 6 — pressure for several σ, µ = 0.3")
        names6 = [f"fig6_pressure_sigma_{m.sigma_mpa:g}mpa.csv" for m in maps6]
        for m, name in zip(maps6, names6, strict=True):
            _write_map_csv(out_dir / name, params, m)
        files.append((6, FIGURES[6], ["fig6.png", *names6]))

        _fig7(out_dir / "fig7.png", cache, reference)
        _write_csv(out_dir / "fig7_frequencies.csv", _FIG7_COLUMNS, _fig7_rows(cache))
        files.append((7, FIGURES[7], ["fig7.png", "fig7_frequencies.csv"]))

        _fig8(out_dir / "fig8.png", cache)
        _write_csv(out_dir / "fig8_unstable_vs_patch.csv", STUDY_COLUMNS, _study_rows(cache, patch_sweep_keys(0.3)))
        files.append((8, FIGURES[8], ["fig8.png", "fig8_unstable_vs_patch.csv"]))

        _fig6_9(out_dir / "fig9.png", params, maps9, "Fig. 9 — pressure for several patch sizes, σ = 1000 MPa, µ = 0.3")
        names9 = [f"fig9_pressure_patch_{m.patch_mm:g}mm.csv" for m in maps9]
        for m, name in zip(maps9, names9, strict=True):
            _write_map_csv(out_dir / name, params, m)
        files.append((9, FIGURES[9], ["fig9.png", *names9]))

        _fig10(out_dir / "fig10.png", cache)
        _write_csv(
            out_dir / "fig10_unstable_vs_patch.csv",
            STUDY_COLUMNS,
            _study_rows(cache, patch_sweep_keys(0.2) + patch_sweep_keys(0.6)),
        )
        files.append((10, FIGURES[10], ["fig10.png", "fig10_unstable_vs_patch.csv"]))
        timing["figures and CSV files"] = time.perf_counter() - t
        timing["total"] = time.perf_counter() - t_start
        cpu = os.times()
        timing["CPU time (user + system, with workers)"] = (
            cpu.user + cpu.system + cpu.children_user + cpu.children_system - cpu_start
        )

        report = out_dir / "report.md"
        text = _report(
            params=params,
            preset=preset,
            cache=cache,
            targets=targets,
            timing=timing,
            files=files,
            sweep_result=sweep_result,
        )
        report.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise InvalidParameterError("out", f"cannot write into {str(out_dir)!r}: {exc}") from None
    return report


_SWEEP_COLUMNS: tuple[str, ...] = (
    "mu",
    "unstable",
    "normal_force_n",
    "contact_length_mm",
    "max_pressure_mpa",
    *(
        f"mode{k}_{q}"
        for k in (1, 2, 3)
        for q in ("frequency_hz", "growth_rate_per_s", "unstable", "disc", "pad_translation", "pad_tilt")
    ),
)


def _sweep_rows(s: Sweep) -> list[list[object]]:
    rows: list[list[object]] = []
    for p in s.points:
        row: list[object] = [
            p.mu,
            p.unstable,
            p.equilibrium.normal_force_n,
            p.equilibrium.contact_length_m * 1e3,
            p.equilibrium.max_pressure_pa / 1e6,
        ]
        for m in p.modes:
            part = m.participation
            row += [m.frequency_hz, m.growth_rate_per_s, m.unstable, part["disc"], part["pad_translation"]]
            row.append(part["pad_tilt"])
        rows.append(row)
    return rows


_FIG7_COLUMNS: tuple[str, ...] = (
    "sigma_mpa",
    "patch_mm",
    "sample",
    "unstable",
    *(f"mode{k}_frequency_hz" for k in (1, 2, 3)),
    *(f"mode{k}_growth_rate_per_s" for k in (1, 2, 3)),
)


def _fig7_rows(cache: StudyCache) -> list[list[object]]:
    rows: list[list[object]] = []
    for s in _FIG7_SIGMAS_MPA:
        r = cache.result(REFERENCE_MU, s, SIGMA_SWEEP_PATCH_MM)
        for i in range(r.samples):
            rows.append(
                [s, SIGMA_SWEEP_PATCH_MM, i, bool(r.unstable_mask[i]), *r.frequency_hz[i], *r.growth_rate_per_s[i]]
            )
    return rows
