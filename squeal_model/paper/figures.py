"""The figures of the paper (spec section 9), drawn with matplotlib's object-oriented API.

Each ``figN`` function returns a :class:`matplotlib.figure.Figure` (no pyplot, no
global backend switch); :func:`save_figure` writes it. The service's figures use the
same helpers (:func:`fraction_axes`), so that both read alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from matplotlib import rc_context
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
    "DOUBLE_COLUMN_IN",
    "DPI",
    "FIGURES",
    "MARKERS",
    "SINGLE_COLUMN_IN",
    "STYLE",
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
    "fraction_axes",
    "print_style",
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


def print_style() -> AbstractContextManager[None]:
    """Matplotlib settings of :data:`STYLE` for the figures drawn inside the ``with`` block."""
    return rc_context(cast(Any, STYLE))


def save_figure(fig: Figure, stem: Path, formats: Sequence[str] = FORMATS) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (300 dpi) and ``stem.pdf`` (vector); return the files written (raises OSError)."""
    FigureCanvasAgg(fig)
    paths = []
    for i, fmt in enumerate(formats):
        path = stem.with_suffix(f".{fmt}")
        fig.savefig(path, dpi=DPI, metadata={"CreationDate": None} if fmt == "pdf" else None)
        paths.append(path)
        if i == 0 and len(formats) > 1 and fig.get_layout_engine() is not None:
            # the layout of the first file is kept for the others: the same positions in every
            # format, and the constrained-layout solver (half the cost of a file) runs once
            fig.set_layout_engine("none")
    return paths


def _pressure_maps(params: ModelParams, maps: Sequence[PressureMap]) -> Figure:
    """Pressure maps stacked under one colour scale, its bar beside the whole stack (single column)."""
    aspect = params.pad_width_m / params.pad_length_m
    panel_h = 0.62 * SINGLE_COLUMN_IN * aspect + 0.32
    fig = Figure(figsize=(SINGLE_COLUMN_IN, 0.45 + panel_h * len(maps)), layout="constrained")
    axes = fig.subplots(len(maps), 1, sharex=True, squeeze=False)[:, 0]
    vmax = max(m.analysis.equilibrium.max_pressure_pa for m in maps) / 1e6
    extent = (0.0, params.pad_length_m * 1e3, 0.0, params.pad_width_m * 1e3)
    image = None
    for ax, m in zip(axes, maps, strict=True):
        p = m.analysis.equilibrium.pressure_pa / 1e6
        image = ax.imshow(
            p, origin="lower", extent=extent, vmin=0.0, vmax=vmax, cmap="viridis", interpolation="nearest"
        )
        ax.set_title(f"{m.label}: max {p.max():.2f} MPa", loc="left")
        ax.set_ylabel("z (mm)")
    axes[-1].set_xlabel("x from the leading edge (mm)")
    assert image is not None
    fig.colorbar(image, ax=list(axes), label="contact pressure (MPa)", fraction=0.05, aspect=12 * len(maps), pad=0.02)
    return fig


def fig2(params: ModelParams, m: PressureMap) -> Figure:
    """Figure 2: the pressure map of the homogeneous pad at mu = 0.3."""
    return _pressure_maps(params, [m])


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
    fig = Figure(figsize=(SINGLE_COLUMN_IN, 2.4), layout="constrained")
    ax = fig.subplots()
    for k, s in enumerate(FIG4_SIGMAS_MPA):
        ax.plot(e_mpa / 1e3, pdf[:, k], label=f"{s:g}")
    ax.set_yscale("log")
    ax.set_ylim(1e-5, None)
    ax.set_xlabel("patch Young modulus E (GPa)")
    ax.set_ylabel("density (1/MPa)")
    ax.legend(title="σ (MPa)", loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


#: Marker of each standard deviation in the fraction plots (readable without colour).
MARKERS = ("o", "s", "^", "v", "D", "P", "X")


def fraction_axes(
    ax: Axes,
    x: np.ndarray,
    fraction: np.ndarray,
    ci95: np.ndarray,
    *,
    label: str,
    marker: str = "o",
    colour: str | None = None,
    dodge: float = 1.0,
    bars_at_zero: bool = True,
) -> None:
    """Unstable fraction in % with its 95 % interval (``fraction`` in [0, 1], ``ci95`` ``(n, 2)``).

    ``dodge`` multiplies ``x`` so that curves lying on each other (all at 0 %) part.
    The service's figures draw their curves with it too.
    """
    frac = 100 * np.asarray(fraction, dtype=float)
    ci = 100 * np.asarray(ci95, dtype=float).reshape(-1, 2)
    yerr = np.array([np.clip(frac - ci[:, 0], 0.0, None), np.clip(ci[:, 1] - frac, 0.0, None)])
    if not bars_at_zero:
        yerr[:, frac == 0] = 0.0
    ax.errorbar(
        np.asarray(x, dtype=float) * dodge, frac, yerr=yerr, fmt="-", marker=marker, ms=3, lw=0.8,
        elinewidth=0.6, capsize=1.5, mfc="white", mew=0.8, color=colour, label=label,
    )  # fmt: skip


def _study_fractions(results: Sequence[StudyResult]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([r.unstable_fraction for r in results]), np.array([r.ci95 for r in results])


def fig5(cache: StudyCache) -> Figure:
    """Figure 5: unstable fraction vs sigma, patch 1.5 mm, mu = 0.3."""
    keys = sigma_sweep_keys()
    fig = Figure(figsize=(SINGLE_COLUMN_IN, 2.4), layout="constrained")
    ax = fig.subplots()
    fraction_axes(
        ax, np.array([k[1] for k in keys]), *_study_fractions(cache.results(keys)), label="this model (95 % CI)"
    )
    ax.plot([1000.0], [30.0], "kx", ms=5, mew=1.2, label="paper: 30 % at 1000 MPa")
    ax.axvline(60.0, color="0.5", ls="--", lw=0.7, label="paper: stable cases from ~60 MPa")
    ax.set_xscale("log")
    ax.set_ylim(-2, 102)
    ax.set_xlabel("standard deviation σ (MPa)")
    ax.set_ylabel("unstable samples (%)")
    ax.legend(loc="lower left", frameon=False)
    return fig


def fig6_9(params: ModelParams, maps: Sequence[PressureMap], title: str = "") -> Figure:
    """Figures 6 and 9: stacked pressure maps under one colour scale (``title`` is the caption's, not drawn)."""
    return _pressure_maps(params, maps)


def fig7(cache: StudyCache, reference: Analysis) -> Figure:
    """Figure 7: the frequencies of every sample for sigma = 50, 500, 1000 MPa (double column)."""
    ref = [m.frequency_hz for m in reference.modes]
    fig = Figure(figsize=(DOUBLE_COLUMN_IN, 3.6), layout="constrained")
    axes = fig.subplots(2, len(FIG7_SIGMAS_MPA), sharey="row", sharex=True)
    style = {"ls": "none", "ms": 1.6, "alpha": 0.75, "mew": 0}
    for c, s in enumerate(FIG7_SIGMAS_MPA):
        r = cache.result(REFERENCE_MU, s, SIGMA_SWEEP_PATCH_MM)
        idx = np.arange(r.samples)
        u = r.unstable_mask
        top, bottom = axes[0, c], axes[1, c]
        top.plot(idx[~u], r.frequency_hz[~u, 2] / 1e3, "o", color="tab:blue", label="stable sample", **style)
        top.plot(idx[u], r.frequency_hz[u, 2] / 1e3, "o", color="tab:red", label="unstable sample", **style)
        top.axhline(ref[2] / 1e3, color="k", lw=0.7, label="homogeneous pad")
        for k, marker in ((0, "o"), (1, "s")):
            bottom.plot(idx[~u], r.frequency_hz[~u, k] / 1e3, marker, color="tab:blue", **style)
            bottom.plot(idx[u], r.frequency_hz[u, k] / 1e3, marker, color="tab:red", **style)
        bottom.axhline(ref[0] / 1e3, color="k", lw=0.7)
        top.set_title(f"σ = {s:g} MPa: {100 * r.unstable_fraction:.1f} % unstable")
        bottom.set_xlabel("sample")
    axes[0, 0].set_ylabel("mode 3, pad translation (kHz)")
    axes[1, 0].set_ylabel("modes 1 and 2 (kHz)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=3, frameon=False, markerscale=3)
    return fig


def _patch_panel(ax: Axes, cache: StudyCache, mu: float, *, dodge: bool = False) -> float:
    """Unstable fraction vs patch edge for every sigma; returns the highest upper CI bound of a non-zero point (%)."""
    keys = patch_sweep_keys(mu)
    results = cache.results(keys)
    n = len(PATCH_GRID_MM)
    top = 0.0
    for i, s in enumerate(PATCH_SIGMAS_MPA):
        part = results[i * n : (i + 1) * n]
        shift = 1.06 ** (i - (len(PATCH_SIGMAS_MPA) - 1) / 2) if dodge else 1.0
        marker = MARKERS[i % len(MARKERS)]
        fraction_axes(
            ax, np.array(PATCH_GRID_MM), *_study_fractions(part), label=f"{s:g}", marker=marker, dodge=shift,
            bars_at_zero=not dodge,
        )  # fmt: skip
        top = max([top, *(100 * r.ci95[1] for r in part if r.unstable)])
    ax.set_xscale("log")
    ax.set_xlabel("patch edge (mm)")
    ax.set_title(f"µ = {mu:g}", loc="left")
    return top


def fig8(cache: StudyCache) -> Figure:
    """Figure 8: unstable fraction vs patch size at mu = 0.3."""
    fig = Figure(figsize=(SINGLE_COLUMN_IN, 2.6), layout="constrained")
    ax = fig.subplots()
    _patch_panel(ax, cache, REFERENCE_MU)
    ax.set_ylim(-2, 102)
    ax.set_ylabel("unstable samples (%)")
    ax.legend(title="σ (MPa)", loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def fig10(cache: StudyCache) -> Figure:
    """Figure 10: unstable fraction vs patch size at mu = 0.2 and 0.6, on the 0–few % scale where they lie."""
    fig = Figure(figsize=(DOUBLE_COLUMN_IN, 2.5), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    top = max(_patch_panel(ax, cache, mu, dodge=True) for ax, mu in zip(axes, (0.2, 0.6), strict=True))
    upper = max(5.0, 1.1 * top)
    zero_bound = 100 * cache.result(0.6, PATCH_SIGMAS_MPA[0], PATCH_GRID_MM[0]).ci95[1]
    for ax in axes:
        ax.set_ylim(-0.04 * upper, upper)
        ax.text(
            0.02, 0.96, f"points at 0 %: 95 % upper bound {zero_bound:.2f} % ({cache.samples} samples)",
            transform=ax.transAxes, va="top", fontsize=6,
        )  # fmt: skip
    axes[0].set_ylabel("unstable samples (%)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, title="σ (MPa)", loc="outside right upper", frameon=False)
    return fig
