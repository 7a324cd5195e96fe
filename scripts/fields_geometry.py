"""Figures and data of docs/fields-and-geometry.md: correlated fields and pad geometry.

Run: .venv/bin/python scripts/fields_geometry.py --out DIR [--samples N] [--part fields|geometry|all]

``fields``: unstable fraction at ``mu = 0.3`` against the correlation length ``l``
for sigma 300, 500 and 1000 MPa, both kernels and both marginals, beside the
patch-size curve of the paper's fig. 8 at the same abscissae (95 % Wilson intervals).

``geometry``: the homogeneous pad's lock-in window (critical ``mu`` at its start
and end) and the unstable fraction of random pads (sigma 500 MPa, patch 1.5 mm,
``mu = 0.3``) against the leading and trailing chamfer length and the width of a
slot at the pad centre; the pressure maps of three geometries with the removed
zones hatched.

Writes PNG figures, one CSV per figure and ``summary.json``. Every number comes
from the library (``squeal_model``); nothing here re-implements the model.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import squeal_model as sm
from squeal_model.correlated import KERNELS, MARGINALS

SIGMAS_MPA = (300.0, 500.0, 1000.0)
LENGTHS_MM = (0.02, 0.1, 0.3, 1.0, 3.0, 10.0)
CHAMFERS_MM = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)
SLOTS_MM = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0)
MU = 0.3
SEED = 2026


def _write_csv(path: Path, header: Sequence[str], rows: list[list[Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _row(result: sm.StudyResult) -> list[Any]:
    return [result.unstable, result.samples, result.unstable / result.samples, *result.ci95]


def fields_part(out: Path, samples: int, lengths_mm: Sequence[float]) -> dict[str, Any]:
    """Unstable fraction against l (correlated) and s (patches); figure, CSV and summary."""
    params = sm.make_params("paper")
    rows: list[list[Any]] = []
    curves: dict[tuple[str, str, float], list[sm.StudyResult]] = {}
    for sigma in SIGMAS_MPA:
        curves[("patch", "truncnormal", sigma)] = [
            sm.run_study(
                params, sm.StudyPoint(mu=MU, sigma_pa=sigma * 1e6, patch_m=s * 1e-3, n_samples=samples, seed=SEED)
            )
            for s in lengths_mm
        ]
        for s, r in zip(lengths_mm, curves[("patch", "truncnormal", sigma)], strict=True):
            rows.append(["patch", "truncnormal", sigma, s, *_row(r)])
        for kernel in KERNELS:
            for marginal in MARGINALS:
                results = []
                for length in lengths_mm:
                    point = sm.StudyPoint(
                        mu=MU,
                        sigma_pa=sigma * 1e6,
                        kernel=kernel,
                        correlation_m=length * 1e-3,
                        marginal=marginal,
                        n_samples=samples,
                        seed=SEED,
                    )
                    r = sm.run_study(params, point)
                    results.append(r)
                    rows.append([kernel, marginal, sigma, length, *_row(r)])
                    print(
                        f"  {kernel} {marginal} sigma {sigma:g} l {length:g} mm: {r.unstable}/{r.samples}", flush=True
                    )
                curves[(kernel, marginal, sigma)] = results
    header = ["field", "marginal", "sigma_mpa", "size_mm", "unstable", "samples", "fraction", "ci95_low", "ci95_high"]
    _write_csv(out / "fraction_vs_correlation.csv", header, rows)

    fig, axes = plt.subplots(1, len(SIGMAS_MPA), figsize=(4.2 * len(SIGMAS_MPA), 3.8), sharey=True)
    styles = {
        ("patch", "truncnormal"): ("k", "o", "-", "patches (fig 8), size s"),
        ("exponential", "truncnormal"): ("C0", "s", "-", "exponential, truncnormal"),
        ("exponential", "lognormal"): ("C0", "s", "--", "exponential, lognormal"),
        ("squared-exponential", "truncnormal"): ("C3", "^", "-", "sq.-exponential, truncnormal"),
        ("squared-exponential", "lognormal"): ("C3", "^", "--", "sq.-exponential, lognormal"),
    }
    x = np.array(lengths_mm)
    for ax, sigma in zip(axes, SIGMAS_MPA, strict=True):
        for (kind, marginal), (color, marker, ls, label) in styles.items():
            res = curves[(kind, marginal, sigma)]
            f = np.array([r.unstable / r.samples for r in res])
            lo = np.array([r.ci95[0] for r in res])
            hi = np.array([r.ci95[1] for r in res])
            ax.errorbar(x, f, yerr=[f - lo, hi - f], color=color, marker=marker, ls=ls, capsize=2, label=label)
        ax.set_xscale("log")
        ax.set_xlabel("correlation length l or patch size s (mm)")
        ax.set_title(f"sigma = {sigma:g} MPa, mu = {MU}")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel(f"unstable fraction ({samples} samples, 95 % Wilson)")
    axes[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(out / "fraction_vs_correlation.png", dpi=120)
    plt.close(fig)
    return {
        "samples": samples,
        "lengths_mm": list(lengths_mm),
        "curves": {f"{k[0]}|{k[1]}|{k[2]:g}": [[r.unstable, r.samples, *r.ci95] for r in v] for k, v in curves.items()},
    }


def _window(params: sm.ModelParams) -> tuple[float, float]:
    """Start and end of the homogeneous pad's first lock-in window (nan: none, or open at the top).

    Swept from 0.05 to 1.0 in steps of 0.01 (bisected to 1e-4); where the pad lifts off
    before mu = 1.0 the sweep stops at the last mu with contact, in steps of 0.1.
    """
    for stop in (1.0, 0.9, 0.8, 0.7, 0.6):
        try:
            s = sm.sweep(params, sm.mu_grid(0.05, stop, 0.01), precision=1e-4)
        except sm.NoContactError:
            continue
        if not s.lock_in:
            return float("nan"), float("nan")
        w = s.lock_in[0]
        return w.mu_start, (float("nan") if w.open_end else w.mu_end)
    return float("nan"), float("nan")


def geometry_part(out: Path, samples: int) -> dict[str, Any]:
    """Design chart (lock-in window and unstable fraction against chamfers and slot) and pressure maps."""
    base = sm.make_params("paper")
    variants: list[tuple[str, float, dict[str, float]]] = []
    variants += [("chamfer_leading", c, {"chamfer_leading_m": c * 1e-3}) for c in CHAMFERS_MM]
    variants += [("chamfer_trailing", c, {"chamfer_trailing_m": c * 1e-3}) for c in CHAMFERS_MM]
    variants += [("slot_centre", w, {"slot_width_m": w * 1e-3}) for w in SLOTS_MM]
    rows: list[list[Any]] = []
    table: dict[str, list[list[float]]] = {}
    for name, length, changes in variants:
        p = base.replace(**changes)
        start, end = _window(p)
        r = sm.run_study(p, sm.StudyPoint(mu=MU, sigma_pa=500e6, patch_m=1.5e-3, n_samples=samples, seed=SEED))
        rows.append([name, length, start, end, *_row(r)])
        table.setdefault(name, []).append([length, start, end, r.unstable / r.samples, *r.ci95])
        print(f"  {name} {length:g} mm: window {start:.4f}-{end:.4f}, unstable {r.unstable}/{r.samples}", flush=True)
    header = ["geometry", "length_mm", "mu_start", "mu_end", "unstable", "samples", "fraction", "ci95_low", "ci95_high"]
    _write_csv(out / "geometry_design_chart.csv", header, rows)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.9))
    labels = {
        "chamfer_leading": "leading chamfer",
        "chamfer_trailing": "trailing chamfer",
        "slot_centre": "centre slot",
    }
    for (name, label), color in zip(labels.items(), ("C0", "C1", "C2"), strict=True):
        t = np.array(table[name])
        a1.fill_between(t[:, 0], t[:, 1], t[:, 2], color=color, alpha=0.25)
        a1.plot(t[:, 0], t[:, 1], color=color, marker="o", label=f"{label}: window start")
        a1.plot(t[:, 0], t[:, 2], color=color, marker="o", ls="--", label=f"{label}: window end")
        a2.errorbar(
            t[:, 0],
            t[:, 3],
            yerr=[t[:, 3] - t[:, 4], t[:, 5] - t[:, 3]],
            color=color,
            marker="o",
            capsize=2,
            label=label,
        )
    a1.axhline(MU, color="grey", lw=0.8, ls=":")
    a1.set_xlabel("chamfer length or slot width (mm)")
    a1.set_ylabel("friction coefficient mu")
    a1.set_title("lock-in window, homogeneous pad (shaded: unstable)")
    a1.legend(fontsize=7)
    a2.set_xlabel("chamfer length or slot width (mm)")
    a2.set_ylabel(f"unstable fraction ({samples} samples)")
    a2.set_title("random pads: sigma 500 MPa, patch 1.5 mm, mu = 0.3")
    a2.set_ylim(-0.03, 1.03)
    a2.legend(fontsize=7)
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "geometry_design_chart.png", dpi=120)
    plt.close(fig)

    # pressure maps with the removed zones hatched
    shown = [
        ("plain pad", {}),
        ("leading chamfer 3 mm", {"chamfer_leading_m": 3e-3}),
        ("centre slot 3 mm", {"slot_width_m": 3e-3}),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained")
    maps = [sm.analyse(base.replace(**c), mu=MU) for _, c in shown]
    vmax = max(a.equilibrium.max_pressure_pa for a in maps) / 1e6
    for ax, (title, changes), a in zip(axes, shown, maps, strict=True):
        p = base.replace(**changes)
        extent = (0.0, p.pad_length_m * 1e3, 0.0, p.pad_width_m * 1e3)
        im = ax.imshow(a.equilibrium.pressure_pa / 1e6, origin="lower", extent=extent, aspect="auto", vmin=0, vmax=vmax)
        removed = ~p.spring_columns
        x_edges = np.arange(p.nx + 1) * p.dx_m * 1e3
        for j0, j1 in _runs(removed):
            ax.axvspan(x_edges[j0], x_edges[j1], facecolor="none", edgecolor="w", hatch="///", lw=0)
        ax.set_title(f"{title}\nmax {a.equilibrium.max_pressure_pa / 1e6:.2f} MPa, mu = {MU}", fontsize=10)
        ax.set_xlabel("x from the leading edge (mm)")
    axes[0].set_ylabel("z (mm)")
    fig.colorbar(im, ax=axes, label="contact pressure (MPa); hatched: no springs")
    fig.savefig(out / "geometry_pressure_maps.png", dpi=120)
    plt.close(fig)
    return {"samples": samples, "design_chart": table}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the parts asked for and write their outputs to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--samples", type=int, default=100, help="samples per study point (default 100)")
    parser.add_argument("--part", choices=("fields", "geometry", "all"), default="all")
    parser.add_argument("--lengths-mm", type=float, nargs="+", default=LENGTHS_MM)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"seed": SEED, "mu": MU}
    t0 = time.perf_counter()
    if args.part in ("geometry", "all"):
        summary["geometry"] = geometry_part(args.out, args.samples)
    if args.part in ("fields", "all"):
        summary["fields"] = fields_part(args.out, args.samples, args.lengths_mm)
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    (args.out / f"summary_{args.part}.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print(f"written to {args.out} in {summary['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
