"""The report of ``squeal uq --out DIR``: Markdown, figures (PNG 300 dpi and PDF) and the samples (CSV).

Figures: the convergence of the probability with its 95 % interval, the Sobol' indices
with their bootstrap intervals (method ``sobol``), the surrogate against the model on
the held-out runs (method ``pce``). Used by the command line only (it writes files).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .uq import UQResult

__all__ = ["samples_csv", "write_report"]


def _save(fig: Figure, out: Path, name: str) -> list[str]:
    fig.savefig(out / f"{name}.png", dpi=300)
    fig.savefig(out / f"{name}.pdf")
    return [f"{name}.png", f"{name}.pdf"]


def convergence_figure(result: UQResult) -> Figure:
    """The running probability estimate and its 95 % interval against the number of samples."""
    fig = Figure(figsize=(6.0, 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    n = np.array([c[0] for c in result.convergence], dtype=float)
    p = np.array([c[1] for c in result.convergence])
    lo = np.array([c[2] for c in result.convergence])
    hi = np.array([c[3] for c in result.convergence])
    ax.fill_between(n, lo, hi, color="C0", alpha=0.25, label="95 % interval")
    ax.plot(n, p, color="C0", label="estimate")
    ax.set_xscale("log")
    ax.set_xlabel("samples")
    ax.set_ylabel(f"P({result.quantity})")
    ax.set_title(f"{result.method}: convergence of the probability", fontsize=10)
    ax.legend()
    return fig


def sobol_figure(result: UQResult) -> Figure:
    """First-order and total Sobol' indices with their bootstrap 95 % intervals."""
    assert result.sobol is not None
    first, total = result.sobol["first"], result.sobol["total"]
    names = list(first)
    fig = Figure(figsize=(max(5.0, 1.1 * len(names) + 2), 4.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    x = np.arange(len(names))
    for offset, kind, data, colour in ((-0.2, "first order", first, "C0"), (0.2, "total", total, "C1")):
        v = np.array([data[k]["value"] for k in names])
        err = np.array([[v[i] - data[k]["low"], data[k]["high"] - v[i]] for i, k in enumerate(names)]).T
        ax.bar(x + offset, v, width=0.4, color=colour, label=kind)
        ax.errorbar(x + offset, v, yerr=np.maximum(err, 0.0), fmt="none", ecolor="k", capsize=3, linewidth=0.8)
    ax.axhline(0.0, color="0.5", linewidth=0.6)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("Sobol' index")
    ax.set_title(f"Sobol' indices of {result.quantity} (bootstrap 95 % intervals)", fontsize=10)
    ax.legend()
    return fig


def surrogate_figure(result: UQResult) -> Figure:
    """The surrogate's prediction against the model on the held-out runs."""
    assert result.held_out is not None and result.pce is not None
    y, yhat = result.held_out
    fig = Figure(figsize=(4.5, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.scatter(y, yhat, s=6, color="C2")
    if y.size:
        lo, hi = float(min(y.min(), yhat.min())), float(max(y.max(), yhat.max()))
        ax.plot([lo, hi], [lo, hi], color="k", linewidth=0.8)
    ax.set_xlabel(f"model ({result.pce['target']})")
    ax.set_ylabel("surrogate")
    ax.set_title(f"held-out runs: R2 {result.pce['held_out_r2']:.3f}, Q2 (LOO) {result.pce['q2']:.3f}", fontsize=10)
    return fig


def samples_csv(result: UQResult) -> str:
    """The model runs as CSV: one column per input, then the quantity."""
    if result.X is None or result.Y is None:
        return ""
    header = ",".join([*result.inputs, result.quantity])
    rows = [",".join(f"{v:.12g}" for v in (*x, y)) for x, y in zip(result.X, result.Y, strict=True)]
    return "\n".join([header, *rows]) + "\n"


def write_report(out: Path, result: UQResult, spec: Mapping[str, Any]) -> Path:
    """Write ``report.md``, ``result.json``, ``samples.csv`` and the figures to ``out``; return the report."""
    out.mkdir(parents=True, exist_ok=True)
    d = result.to_dict()
    figures: list[str] = []
    if result.convergence:
        figures += _save(convergence_figure(result), out, "uq_convergence")
    if result.sobol is not None:
        figures += _save(sobol_figure(result), out, "uq_sobol")
    if result.held_out is not None and result.pce is not None:
        figures += _save(surrogate_figure(result), out, "uq_surrogate")
    (out / "result.json").write_text(json.dumps(d, indent=1) + "\n", encoding="utf-8")
    csv = samples_csv(result)
    if csv:
        (out / "samples.csv").write_text(csv, encoding="utf-8")
    lo, hi = d["interval"]
    lines = [
        "# Uncertainty propagation",
        "",
        f"Method `{d['method']}`, quantity `{d['quantity']}`"
        + (f" above {d['threshold']:g}" if d["threshold"] is not None else "")
        + f", seed {d['seed']}: {d['samples']} samples, {d['model_evaluations']} model runs.",
        "",
        f"**Probability {d['probability']:.4g}, 95 % interval [{lo:.4g}, {hi:.4g}].**",
        "",
        "## Inputs",
        "",
        "```json",
        json.dumps(dict(spec), indent=1),
        "```",
        "",
    ]
    if result.sobol is not None:
        lines += ["## Sobol' indices", "", "| input | first order | 95 % | total | 95 % |", "|---|---|---|---|---|"]
        for name in result.sobol["first"]:
            f, t = result.sobol["first"][name], result.sobol["total"][name]
            lines.append(
                f"| {name} | {f['value']:.4f} | [{f['low']:.4f}, {f['high']:.4f}] | {t['value']:.4f} "
                f"| [{t['low']:.4f}, {t['high']:.4f}] |"
            )
        lines.append("")
    if result.subset is not None:
        lines += [
            f"Subset simulation: coefficient of variation {d['cov']:.3g} (of the mean of "
            f"{len(d['replicates'])} independent runs); levels of the first run:",
            "",
        ]
        lines += [f"- margin above {lv['threshold']:.6g}: probability {lv['probability']:.4g}" for lv in d["levels"]]
        lines += ["", "| run | probability | its own cov |", "|---|---|---|"]
        lines += [f"| {i} | {r['probability']:.4g} | {r['cov']:.3g} |" for i, r in enumerate(d["replicates"])]
        lines.append("")
    if result.pce is not None:
        lines += [
            f"Surrogate (polynomial chaos of `{d['target']}`, degree {d['degree']}): Q2 (leave-one-out) "
            f"{d['q2']:.4f}, held-out R2 {d['held_out_r2']:.4f}; surrogate probability "
            f"{d['surrogate_probability']:.4g} (95 % of its own sampling [{d['surrogate_interval'][0]:.4g}, "
            f"{d['surrogate_interval'][1]:.4g}]).",
            "",
        ]
    for note in d["notes"]:
        lines.append(f"- {note}")
    lines.append("")
    for name in figures:
        if name.endswith(".png"):
            lines += [f"![{name[:-4]}]({name})", ""]
    report = out / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return report
