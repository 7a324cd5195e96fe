"""PNG figures of a study result (matplotlib, object-oriented API, no global state)."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

__all__ = ["FIGURES", "render_figure"]

_MAX_PANELS = 12


def _panels(points: list[dict[str, Any]], x_key: str, line_key: str, x_label: str, line_label: str) -> bytes:
    """One panel per mu: unstable samples (%) vs ``x_key``, one curve per ``line_key`` (the reproduction's style)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from squeal_model.paper.figures import DPI, MARKERS, SINGLE_COLUMN_IN, fraction_axes, print_style

    mus = sorted({p["mu"] for p in points})[:_MAX_PANELS]
    with print_style():
        fig = Figure(figsize=(SINGLE_COLUMN_IN * 1.4, 2.3 * len(mus)), layout="constrained")
        axes = fig.subplots(len(mus), 1, squeeze=False)[:, 0]
        for ax, mu in zip(axes, mus, strict=True):
            at_mu = [p for p in points if p["mu"] == mu]
            for i, line in enumerate(sorted({p[line_key] for p in at_mu})):
                pts = sorted((p for p in at_mu if p[line_key] == line), key=lambda p: p[x_key])
                fraction_axes(
                    ax,
                    np.array([p[x_key] for p in pts]),
                    np.array([p["unstable_fraction"] for p in pts]),
                    np.array([p["ci95"] for p in pts]),
                    label=f"{line:g}",
                    marker=MARKERS[i % len(MARKERS)],
                )
            ax.set_xscale("log")
            ax.set_xlabel(x_label)
            ax.set_ylabel("unstable samples (%)")
            ax.set_ylim(-2, 102)
            ax.set_title(f"µ = {mu:g}", loc="left")
            ax.legend(title=line_label, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        buf = io.BytesIO()
        FigureCanvasAgg(fig)
        fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _size(points: list[dict[str, Any]]) -> tuple[str, str]:
    """The size coordinate's key and label: patch edge, or correlation length (spec section 11)."""
    if points and points[0].get("patch_mm") is None:
        p = points[0]
        return "correlation_mm", f"correlation length l, {p['kernel']} kernel, {p['marginal']} (mm)"
    return "patch_mm", "patch edge (mm)"


def _vs_patch(points: list[dict[str, Any]]) -> bytes:
    key, label = _size(points)
    return _panels(points, key, "sigma_mpa", label, "σ (MPa)")


def _vs_sigma(points: list[dict[str, Any]]) -> bytes:
    key, _ = _size(points)
    return _panels(
        points, "sigma_mpa", key, "standard deviation σ (MPa)", "l (mm)" if key != "patch_mm" else "patch (mm)"
    )


FIGURES: dict[str, Callable[[list[dict[str, Any]]], bytes]] = {
    "unstable-vs-patch": _vs_patch,
    "unstable-vs-sigma": _vs_sigma,
}


def render_figure(name: str, points: list[dict[str, Any]]) -> bytes:
    """Render figure ``name`` of :data:`FIGURES` from result points; one panel per mu (at most 12)."""
    return FIGURES[name](points)
