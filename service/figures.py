"""PNG figures of a study result (matplotlib, object-oriented API, no global state)."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

__all__ = ["FIGURES", "render_figure"]

_MAX_PANELS = 12


def _panels(points: list[dict[str, Any]], x_key: str, line_key: str, x_label: str, line_label: str) -> bytes:
    from matplotlib.figure import Figure

    mus = sorted({p["mu"] for p in points})[:_MAX_PANELS]
    fig = Figure(figsize=(6.4, 3.6 * len(mus)), layout="constrained")
    axes = fig.subplots(len(mus), 1, squeeze=False)[:, 0]
    for ax, mu in zip(axes, mus, strict=True):
        at_mu = [p for p in points if p["mu"] == mu]
        for line in sorted({p[line_key] for p in at_mu}):
            pts = sorted((p for p in at_mu if p[line_key] == line), key=lambda p: p[x_key])
            x = [p[x_key] for p in pts]
            y = [p["unstable_fraction"] for p in pts]
            lo = [max(0.0, p["unstable_fraction"] - p["ci95"][0]) for p in pts]
            hi = [max(0.0, p["ci95"][1] - p["unstable_fraction"]) for p in pts]
            ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=3, label=f"{line_label} = {line:g}")
        ax.set_xlabel(x_label)
        ax.set_ylabel("unstable fraction")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(f"mu = {mu:g}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _size(points: list[dict[str, Any]]) -> tuple[str, str]:
    """The size coordinate's key and label: patch edge, or correlation length (spec section 11)."""
    if points and points[0].get("patch_mm") is None:
        p = points[0]
        return "correlation_mm", f"correlation length l, {p['kernel']} kernel, {p['marginal']} (mm)"
    return "patch_mm", "patch size (mm)"


def _vs_patch(points: list[dict[str, Any]]) -> bytes:
    key, label = _size(points)
    return _panels(points, key, "sigma_mpa", label, "sigma (MPa)")


def _vs_sigma(points: list[dict[str, Any]]) -> bytes:
    key, _ = _size(points)
    return _panels(
        points, "sigma_mpa", key, "standard deviation sigma (MPa)", "l (mm)" if key != "patch_mm" else "patch (mm)"
    )


FIGURES: dict[str, Callable[[list[dict[str, Any]]], bytes]] = {
    "unstable-vs-patch": _vs_patch,
    "unstable-vs-sigma": _vs_sigma,
}


def render_figure(name: str, points: list[dict[str, Any]]) -> bytes:
    """Render figure ``name`` of :data:`FIGURES` from result points; one panel per mu (at most 12)."""
    return FIGURES[name](points)
