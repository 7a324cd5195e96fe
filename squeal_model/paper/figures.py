"""The figures of the paper (spec section 9), drawn with matplotlib's object-oriented API.

Each ``figN`` function returns a :class:`matplotlib.figure.Figure` (no pyplot, no
global backend switch); :func:`save_figure` writes it. The service's figures use the
same helpers (:func:`fraction_axes`), so that both read alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..fields import truncated_normal_pdf
from ..params import ModelParams
from ..results import Analysis, StudyResult, Sweep
from .campaign import (
    FIG4_SIGMAS_MPA,
    FIG7_SIGMAS_MPA,
    PATCH_GRID_MM,
    PATCH_SIGMAS_MPA,
    REFERENCE_MU,
    SIGMA_SWEEP_PATCH_MM,
    StudyCache,
    patch_sweep_keys,
    sigma_sweep_keys,
)

__all__ = [
    "DPI",
    "FIGURES",
    "PressureMap",
    "fig2",
    "fig3",
    "fig4",
    "fig4_data",
    "fig5",
    "fig6_9",
    "fig7",
    "fig8",
    "fig10",
    "save_figure",
]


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

#: Resolution of the PNG files (a journal's minimum for line art and halftones).
DPI = 300
#: Width of a figure that fits one journal column (inches, 85 mm).
SINGLE_COLUMN_IN = 85 / 25.4
#: Width of a figure spanning both columns (inches, 175 mm).
DOUBLE_COLUMN_IN = 175 / 25.4
#: Fonts, lines and markers sized for print at those widths.
STYLE: dict[str, Any] = {
    "font.size": 7.5,
    "axes.titlesize": 7.5,
    "axes.labelsize": 7.5,
    "legend.fontsize": 6.5,
    "xtick.labelsize": 6.5,
    "ytick.labelsize": 6.5,
    "lines.linewidth": 1.0,
    "lines.markersize": 3.0,
    "axes.linewidth": 0.6,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02,
}
#: The formats every figure is written in: a 300 dpi raster and a vector file.
FORMATS = ("png", "pdf")


@dataclass(frozen=True, slots=True)
class PressureMap:
    """One pressure map of figures 2, 6 and 9: its label, condition and analysis."""

    label: str
    sigma_mpa: float
    patch_mm: float
    analysis: Analysis


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (300 dpi) and ``stem.pdf`` (vector); return the files written (raises OSError)."""
    FigureCanvasAgg(fig)
    paths = []
    for fmt in formats:
        path = stem.with_suffix(f".{fmt}")
        fig.savefig(path, dpi=DPI, metadata={"CreationDate": None} if fmt == "pdf" else None)
        paths.append(path)
    return paths


_MAP_WIDTH_IN = 6.0
_MAP_PANEL_IN = 2.95
_MAP_MARGINS_IN = (0.55, 0.55)


def _map_figure(n: int) -> Figure:
    """An empty figure sized for ``n`` stacked pressure maps of the pad."""
    return Figure(figsize=(_MAP_WIDTH_IN, sum(_MAP_MARGINS_IN) + n * _MAP_PANEL_IN))


def _pressure_axes(fig: Figure, params: ModelParams, maps: Sequence[PressureMap], title: str) -> None:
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


def fig2(params: ModelParams, m: PressureMap) -> Figure:
    """Figure 2: the pressure map of the homogeneous pad at mu = 0.3."""
    fig = _map_figure(1)
    _pressure_axes(fig, params, [m], "Fig. 2 — pressure, homogeneous pad, µ = 0.3")
    return fig


#: Colour of each tracked branch (spec section 14), the same in every figure.
BRANCH_COLOURS = {"disc": "tab:blue", "pad_translation": "tab:green", "pad_tilt": "tab:orange"}
#: Label of each branch.
BRANCH_LABELS = {"disc": "disc", "pad_translation": "pad translation", "pad_tilt": "pad tilt"}


def fig3(s: Sweep) -> Figure:
    """Figure 3: frequencies and growth rates of the homogeneous pad over the sweep, by tracked branch."""
    fig = Figure(figsize=(SINGLE_COLUMN_IN, 4.6), layout="constrained")
    ax_f, ax_g = fig.subplots(2, 1, sharex=True, height_ratios=(1.4, 1.0))
    for i, w in enumerate(s.lock_in):
        for ax in (ax_f, ax_g):
            ax.axvspan(w.mu_start, w.mu_end, color="0.88", lw=0, label="lock-in" if i == 0 else None)
    for name in s.branch_names:
        colour, label = BRANCH_COLOURS[name], BRANCH_LABELS[name]
        ax_f.plot(s.mu, s.branch(name, s.frequency_hz) / 1e3, "-", lw=1.2, color=colour, label=label)
        ax_g.plot(s.mu, s.branch(name, s.growth_rate_per_s), "-", lw=1.2, color=colour, label=label)
    ax_f.plot([REFERENCE_MU] * 2, [7.714, 4.326], "kx", ms=6, mew=1.2, label="paper, µ = 0.3")
    ax_f.set_ylabel("frequency (kHz)")
    ax_f.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    ax_g.axhline(0.0, color="0.5", lw=0.6)
    ax_g.set_ylabel("growth rate (1/s)")
    ax_g.set_xlabel("friction coefficient µ")
    ax_g.set_xlim(float(s.mu[0]), float(s.mu[-1]))
    return fig


def fig4_data(params: ModelParams) -> tuple[np.ndarray, np.ndarray]:
    """Figure 4 data: modulus grid (MPa) and the truncated-Gaussian densities (1/MPa), one column per sigma."""
    e0 = params.young_modulus_pa
    e = np.linspace(0.0, 2 * e0, 3001)
    pdf = np.stack([truncated_normal_pdf(e, e0, s * 1e6) * 1e6 for s in FIG4_SIGMAS_MPA], axis=1)
    return e / 1e6, pdf


def fig4(e_mpa: np.ndarray, pdf: np.ndarray) -> Figure:
    """Figure 4: the truncated Gaussian of the patch modulus for several sigma."""
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.12, top=0.92)
    for k, s in enumerate(FIG4_SIGMAS_MPA):
        ax.plot(e_mpa, pdf[:, k], lw=1.2, label=f"σ = {s:g} MPa")
    ax.set_yscale("log")
    ax.set_ylim(1e-5, None)
    ax.set_xlabel("patch Young modulus E (MPa)")
    ax.set_ylabel("probability density (1/MPa)")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 4 — N(3000 MPa, σ²) truncated to ±3σ")
    return fig


def fraction_axes(ax: Axes, x: np.ndarray, results: Sequence[StudyResult], *, label: str) -> None:
    frac = np.array([r.unstable_fraction for r in results]) * 100
    lo = np.array([r.ci95[0] for r in results]) * 100
    hi = np.array([r.ci95[1] for r in results]) * 100
    yerr = (np.clip(frac - lo, 0.0, None), np.clip(hi - frac, 0.0, None))
    ax.errorbar(x, frac, yerr=yerr, fmt=".-", ms=4, lw=1, capsize=2, label=label)


def fig5(cache: StudyCache) -> Figure:
    """Figure 5: unstable fraction vs sigma, patch 1.5 mm, mu = 0.3."""
    keys = sigma_sweep_keys()
    fig = Figure(figsize=(7.0, 4.2))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.12, top=0.92)
    fraction_axes(ax, np.array([k[1] for k in keys]), cache.results(keys), label="this model (95 % CI)")
    ax.plot([1000.0], [30.0], "kx", ms=8, label="paper: 30 % at 1000 MPa")
    ax.axvline(60.0, color="0.6", ls="--", lw=0.8, label="paper: stable cases from ~60 MPa")
    ax.set_xscale("log")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("standard deviation σ (MPa)")
    ax.set_ylabel("unstable samples (%)")
    ax.legend(fontsize=8)
    ax.set_title(f"Fig. 5 — patch {SIGMA_SWEEP_PATCH_MM:g} mm, µ = 0.3, {cache.samples} samples per point")
    return fig


def fig6_9(params: ModelParams, maps: Sequence[PressureMap], title: str) -> Figure:
    """Figures 6 and 9: stacked pressure maps under one colour scale."""
    fig = _map_figure(len(maps))
    _pressure_axes(fig, params, maps, title)
    return fig


def fig7(cache: StudyCache, reference: Analysis) -> Figure:
    """Figure 7: the frequencies of every sample for sigma = 50, 500, 1000 MPa."""
    ref = [m.frequency_hz for m in reference.modes]
    fig = Figure(figsize=(10.0, 6.0))
    axes = fig.subplots(2, len(FIG7_SIGMAS_MPA), sharey="row")
    fig.subplots_adjust(left=0.09, right=0.98, bottom=0.09, top=0.9, wspace=0.08, hspace=0.2)
    for c, s in enumerate(FIG7_SIGMAS_MPA):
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
    return fig


def _patch_panel(ax: Axes, cache: StudyCache, mu: float) -> None:
    keys = patch_sweep_keys(mu)
    results = cache.results(keys)
    n = len(PATCH_GRID_MM)
    for i, s in enumerate(PATCH_SIGMAS_MPA):
        fraction_axes(ax, np.array(PATCH_GRID_MM), results[i * n : (i + 1) * n], label=f"σ = {s:g} MPa")
    ax.set_xscale("log")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("patch edge (mm)")
    ax.set_ylabel("unstable samples (%)")
    ax.set_title(f"µ = {mu:g}", fontsize=10)


def fig8(cache: StudyCache) -> Figure:
    """Figure 8: unstable fraction vs patch size at mu = 0.3."""
    fig = Figure(figsize=(7.0, 4.6))
    ax = fig.subplots()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.11, top=0.87)
    _patch_panel(ax, cache, REFERENCE_MU)
    ax.legend(fontsize=8, ncol=2)
    fig.suptitle(f"Fig. 8 — unstable samples vs patch size, {cache.samples} samples per point")
    return fig


def fig10(cache: StudyCache) -> Figure:
    """Figure 10: unstable fraction vs patch size at mu = 0.2 and 0.6."""
    fig = Figure(figsize=(11.0, 4.6))
    axes = fig.subplots(1, 2, sharey=True)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.11, top=0.87, wspace=0.05)
    for ax, mu in zip(axes, (0.2, 0.6), strict=True):
        _patch_panel(ax, cache, mu)
    axes[1].set_ylabel("")
    axes[0].legend(fontsize=8, ncol=2)
    fig.suptitle(f"Fig. 10 — unstable samples vs patch size, {cache.samples} samples per point")
    return fig
