"""PNG figures of a study result (matplotlib, object-oriented API, no global state).

A figure is bounded whatever the grid: at most :data:`_MAX_PANELS` panels (one per friction
coefficient) of at most :data:`MAX_LINES` curves each (values spread evenly over the grid's,
the smallest and the largest included; the panel's title says how many are shown). A grid of
1 x 1000 x 1 points drew 1000 curves and a legend of 1000 entries: 39 s and 510 MB. The service
renders figures in its workers and keeps each study's (:class:`FigureCache`).
"""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Any

__all__ = ["FIGURES", "MAX_LINES", "FigureCache", "render_figure", "spread"]

_MAX_PANELS = 12
MAX_LINES = 8
"""Curves of one panel at most."""


def spread(values: list[Any], n: int) -> list[Any]:
    """At most ``n`` of the sorted ``values``, spread evenly, the first and the last included."""
    if len(values) <= n:
        return values
    if n == 1:
        return values[:1]
    picks = sorted({round(i * (len(values) - 1) / (n - 1)) for i in range(n)})
    return [values[i] for i in picks]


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
            every = sorted({p[line_key] for p in at_mu})
            lines = spread(every, MAX_LINES)
            for i, line in enumerate(lines):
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
            # plain numbers (1, 2, 5 mm), not 10^0 and 2x10^0, on the major and the labelled minor ticks
            ax.xaxis.set_major_formatter(_plain_log_formatter())
            ax.xaxis.set_minor_formatter(_plain_log_formatter(labelOnlyBase=False, minor_thresholds=(2, 0.5)))
            ax.set_xlabel(x_label)
            ax.set_ylabel("unstable samples (%)")
            ax.set_ylim(-2, 102)
            what = line_label.split(" ")[0]
            shown = f" ({len(lines)} of {len(every)} {what} values)" if len(lines) < len(every) else ""
            ax.set_title(f"µ = {mu:g}{shown}", loc="left")
            ax.legend(title=line_label, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        buf = io.BytesIO()
        FigureCanvasAgg(fig)
        fig.savefig(buf, format="png", dpi=DPI)
    return buf.getvalue()


def _plain_log_formatter(**kwargs: Any) -> Any:
    """A log axis' tick labels as plain numbers (``0.5``, ``1``, ``2``, ``10``), not ``10^0``, ``2x10^0``."""
    from matplotlib.ticker import LogFormatter

    class PlainLog(LogFormatter):  # LogFormatter chooses the ticks to label; this writes them
        def _num_to_string(self, x: float, vmin: float, vmax: float) -> str:
            return f"{x:g}"

    return PlainLog(**kwargs)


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


class FigureCache:
    """PNG figures of ended studies by ``(study id, figure name)``: each is rendered once.

    An ended study's result does not change, so a figure rendered once serves every later
    request; requests that arrive while it renders wait for that one rendering. At most
    ``capacity`` figures are kept (the least recently used goes first); a figure is a few
    hundred kilobytes at most (the bounds above).
    """

    def __init__(self, capacity: int = 64) -> None:
        import collections

        self.capacity = capacity
        self._done: collections.OrderedDict[tuple[str, str], bytes] = collections.OrderedDict()
        self._rendering: dict[tuple[str, str], Any] = {}
        self.renders = 0

    async def get(self, key: tuple[str, str], render: Callable[[], Any]) -> bytes:
        """The figure of ``key``, from ``await render()`` the first time."""
        import asyncio

        png = self._done.get(key)
        if png is not None:
            self._done.move_to_end(key)
            return png
        pending = self._rendering.get(key)
        if pending is None:
            pending = asyncio.ensure_future(render())
            self._rendering[key] = pending
            self.renders += 1

            def settle(task: Any) -> None:
                self._rendering.pop(key, None)
                if not task.cancelled() and task.exception() is None:
                    self._done[key] = task.result()
                    while len(self._done) > self.capacity:
                        self._done.popitem(last=False)

            pending.add_done_callback(settle)
        result: bytes = await asyncio.shield(pending)
        return result
