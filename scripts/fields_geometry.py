"""Figures and numbers of docs/fields-and-geometry.md: correlated fields and pad geometry.

Run: .venv/bin/python scripts/fields_geometry.py --out docs/figures/fields-geometry [--samples 1000]
     [--part fields|geometry|all]

``fields``: unstable fraction at ``mu = 0.3`` against the correlation length ``l`` for
sigma 300, 500 and 1000 MPa, both kernels and both marginals, beside the patch-size
curve of the paper's fig. 8 (patch sizes that include 1.5, 2 and 3 times every ``l``),
with 95 % Wilson intervals; the patch size each correlated point behaves like.

``geometry``: the homogeneous pad's unstable ranges of ``mu`` (grid step 0.001, undamped
and with 1 % disc damping) and the unstable fraction of random pads (sigma 500 MPa,
patch 1.5 mm) at several ``mu`` against the leading and trailing chamfer length and the
width of a slot at the pad centre; for the plain pad and the 3 mm chamfers and slot, the
unstable fraction at sigma 500 and 1000 MPa, patches 1.5 and 5 mm and ``mu`` 0.2 to 0.4;
the pressure maps of three geometries with the removed zones hatched.

Writes PNG figures, one CSV per table and ``summary_<part>.json``, and prints the
Markdown tables of the page. Every number comes from the library (``squeal_model``);
nothing here re-implements the model.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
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
#: the lengths whose equivalent patch size is compared (1.5, 2 and 3 times l are in PATCHES_MM)
COMPARED_MM = (0.3, 1.0, 3.0, 10.0)
FACTORS = (1.5, 2.0, 3.0)
#: the patch curve falls monotonically up to this size at every sigma; beyond it a few patches cover
#: the 30 x 20 mm pad and the fraction depends on how they fall on it (10 mm below 9 and 15 mm), so an
#: equivalent patch size is read only up to here (for l up to 3 mm)
MONOTONE_UP_TO_MM = 9.0
PATCHES_MM = tuple(sorted({*LENGTHS_MM, 0.05, 0.2, 0.5, *(round(f * c, 6) for f in FACTORS for c in COMPARED_MM)}))
CHAMFERS_MM = (0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0)
SLOTS_MM = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0)
#: the random pads' friction grid: every point of it is a study of the same pads (the same seed)
FINE_MUS = tuple(round(0.05 + 0.005 * i, 3) for i in range(111))  # 0.05 ... 0.6
#: friction coefficients of the design chart's random-pad panels (points of FINE_MUS)
CHART_MUS = (0.2, 0.25, 0.28, 0.3, 0.32, 0.35)
#: the scope table: plain pad and 3 mm geometries over these fields and friction coefficients
SCOPE_GEOMETRIES: tuple[tuple[str, dict[str, float]], ...] = (
    ("plain", {}),
    ("leading chamfer 3 mm", {"chamfer_leading_m": 3e-3}),
    ("trailing chamfer 3 mm", {"chamfer_trailing_m": 3e-3}),
    ("centre slot 3 mm", {"slot_width_m": 3e-3}),
)
SCOPE_FIELDS = ((500.0, 1.5), (500.0, 5.0), (1000.0, 1.5), (1000.0, 5.0))
SCOPE_MUS = (0.2, 0.25, 0.3, 0.31, 0.35, 0.4)  # points of FINE_MUS
MU = 0.3
SEED = 2026


def _write_csv(path: Path, header: Sequence[str], rows: list[list[Any]]) -> None:
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _row(result: sm.StudyResult) -> list[Any]:
    return [result.unstable, result.samples, result.unstable / result.samples, *result.ci95]


def _pct(result: sm.StudyResult) -> str:
    """``70.0 % [67.1-72.8]``: the fraction and its 95 % Wilson interval, in percent."""
    lo, hi = result.ci95
    return f"{100 * result.unstable / result.samples:.1f} % [{100 * lo:.1f}-{100 * hi:.1f}]"


def _somewhere(results: Sequence[sm.StudyResult]) -> tuple[int, int, float, float]:
    """Pads unstable at one friction coefficient of ``results`` at least (the same pads in every result)."""
    mask = np.logical_or.reduce([r.unstable_mask for r in results])
    n, k = int(mask.size), int(mask.sum())
    return k, n, *sm.wilson_interval(k, n)


def _pct_counts(k: int, n: int, lo: float, hi: float) -> str:
    return f"{100 * k / n:.1f} % [{100 * lo:.1f}-{100 * hi:.1f}]"


def _overlap(a: sm.StudyResult, b: sm.StudyResult) -> bool:
    return a.ci95[0] <= b.ci95[1] and b.ci95[0] <= a.ci95[1]


def _equivalent_patch_mm(fraction: float, sizes: Sequence[float], fractions: Sequence[float]) -> float:
    """Patch size whose unstable fraction equals ``fraction``.

    Linear in ``log s`` between the first two neighbouring patch sizes (from the smallest)
    whose fractions bracket it; nan where none do.
    """
    for i in range(len(sizes) - 1):
        s0, f0, s1, f1 = sizes[i], fractions[i], sizes[i + 1], fractions[i + 1]
        if min(f0, f1) <= fraction <= max(f0, f1) and f0 != f1:
            t = (fraction - f0) / (f1 - f0)
            return float(math.exp(math.log(s0) + t * (math.log(s1) - math.log(s0))))
    return float("nan")


def fields_part(out: Path, samples: int) -> dict[str, Any]:
    """Unstable fraction against l (correlated) and s (patches); figure, CSV, tables and summary."""
    params = sm.make_params("paper")
    rows: list[list[Any]] = []
    patches: dict[float, dict[float, sm.StudyResult]] = {}
    curves: dict[tuple[str, str, float], dict[float, sm.StudyResult]] = {}
    for sigma in SIGMAS_MPA:
        points = [
            sm.StudyPoint(mu=MU, sigma_pa=sigma * 1e6, patch_m=s * 1e-3, n_samples=samples, seed=SEED)
            for s in PATCHES_MM
        ]
        patches[sigma] = dict(zip(PATCHES_MM, sm.run_studies(params, points), strict=True))
        for s, r in patches[sigma].items():
            rows.append(["patch", "truncnormal", sigma, s, *_row(r)])
        for kernel in KERNELS:
            for marginal in MARGINALS:
                results = {}
                for length in LENGTHS_MM:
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
                    results[length] = r
                    rows.append([kernel, marginal, sigma, length, *_row(r)])
                    print(f"  {kernel} {marginal} sigma {sigma:g} l {length:g} mm: {_pct(r)}", flush=True)
                curves[(kernel, marginal, sigma)] = results
    header = ["field", "marginal", "sigma_mpa", "size_mm", "unstable", "samples", "fraction", "ci95_low", "ci95_high"]
    _write_csv(out / "fraction_vs_correlation.csv", header, rows)

    # which patch size a correlation length behaves like
    print(
        "\n| sigma (MPa) | kernel | `l` (mm) | correlated | patch 1.5 `l` | patch 2 `l` | patch 3 `l` "
        "| like a patch of |"
    )
    print("|---|---|---|---|---|---|---|---|")
    compare_rows: list[list[Any]] = []
    equivalent: dict[str, list[float]] = {}
    for sigma in SIGMAS_MPA:
        sizes = [s for s in PATCHES_MM if s <= MONOTONE_UP_TO_MM]
        fr = [patches[sigma][s].unstable / patches[sigma][s].samples for s in sizes]
        for kernel in KERNELS:
            for length in COMPARED_MM:
                r = curves[(kernel, "truncnormal", sigma)][length]
                cells = []
                for f in FACTORS:
                    p = patches[sigma][round(f * length, 6)]
                    cells.append(_pct(p) + ("" if _overlap(r, p) else " (outside)"))
                s_eq = (
                    _equivalent_patch_mm(r.unstable / r.samples, sizes, fr)
                    if max(FACTORS) * length <= MONOTONE_UP_TO_MM
                    else float("nan")
                )
                equivalent.setdefault(kernel, []).append(s_eq / length)
                ratio = "-" if math.isnan(s_eq) else f"{s_eq / length:.1f} `l`"
                print(f"| {sigma:g} | {kernel} | {length:g} | {_pct(r)} | {' | '.join(cells)} | {ratio} |")
                compare_rows.append([sigma, kernel, length, *_row(r), s_eq])
    _write_csv(
        out / "equivalent_patch.csv",
        [
            "sigma_mpa",
            "kernel",
            "l_mm",
            "unstable",
            "samples",
            "fraction",
            "ci95_low",
            "ci95_high",
            "equivalent_patch_mm",
        ],
        compare_rows,
    )
    for kernel, ratios in equivalent.items():
        finite = [x for x in ratios if not math.isnan(x)]
        if finite:
            print(
                f"  {kernel}: equivalent patch {min(finite):.2f}-{max(finite):.2f} l (median {np.median(finite):.2f})"
            )

    fig, axes = plt.subplots(1, len(SIGMAS_MPA), figsize=(4.2 * len(SIGMAS_MPA), 3.8), sharey=True)
    styles = {
        ("exponential", "truncnormal"): ("C0", "s", "-", "exponential, truncnormal"),
        ("exponential", "lognormal"): ("C0", "s", "--", "exponential, lognormal"),
        ("squared-exponential", "truncnormal"): ("C3", "^", "-", "sq.-exponential, truncnormal"),
        ("squared-exponential", "lognormal"): ("C3", "^", "--", "sq.-exponential, lognormal"),
    }
    for ax, sigma in zip(axes, SIGMAS_MPA, strict=True):
        series = [("k", "o", "-", "patches (fig 8), size s", patches[sigma])]
        series += [(*style, curves[(kind, marginal, sigma)]) for (kind, marginal), style in styles.items()]
        for color, marker, ls, label, res in series:
            x = np.array(list(res))
            frac = np.array([r.unstable / r.samples for r in res.values()])
            lo = np.array([r.ci95[0] for r in res.values()])
            hi = np.array([r.ci95[1] for r in res.values()])
            ax.errorbar(
                x, frac, yerr=[frac - lo, hi - frac], color=color, marker=marker, ms=4, ls=ls, capsize=2, label=label
            )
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
        "patches": {
            f"{k:g}": {f"{s:g}": [r.unstable, r.samples, *r.ci95] for s, r in v.items()} for k, v in patches.items()
        },
        "curves": {
            f"{k[0]}|{k[1]}|{k[2]:g}": {f"{s:g}": [r.unstable, r.samples, *r.ci95] for s, r in v.items()}
            for k, v in curves.items()
        },
    }


def unstable_ranges(params: sm.ModelParams, step: float = 0.001) -> list[tuple[float, float]]:
    """Ranges of ``mu`` in [0.05, 1] where the homogeneous pad has an unstable mode, on a grid of ``step``.

    Where the pad lifts off before ``mu = 1`` the grid stops at the last ``mu`` with contact
    (tried in steps of 0.05).
    """
    k_h = sm.column_stiffness(params, sm.homogeneous_field(params))
    for stop in np.arange(1.0, 0.3, -0.05):
        mus = sm.mu_grid(0.05, float(stop), step)
        try:
            eq = sm.solve_equilibrium_batch(params, np.broadcast_to(k_h, (mus.size, params.nx)), mus)
        except sm.NoContactError:
            continue
        flags = sm.complex_modes_batch(params, eq.stiffness).system_unstable
        idx = np.flatnonzero(flags)
        if idx.size == 0:
            return []
        breaks = np.flatnonzero(np.diff(idx) > 1)
        starts, ends = np.r_[idx[0], idx[breaks + 1]], np.r_[idx[breaks], idx[-1]]
        return [(float(mus[a]), float(mus[b])) for a, b in zip(starts, ends, strict=True)]
    raise sm.NoContactError("no contact at mu = 0.35")


def _fmt_ranges(ranges: list[tuple[float, float]]) -> str:
    return ", ".join(f"{a:.3f}" if a == b else f"{a:.3f}-{b:.3f}" for a, b in ranges) or "none"


def geometry_part(out: Path, samples: int) -> dict[str, Any]:
    """Design chart, the 3 mm geometries' scope table and the pressure maps."""
    base = sm.make_params("paper")
    damped = base.replace(disc_damping_ratio=0.01)
    variants: list[tuple[str, float, dict[str, float]]] = []
    variants += [("chamfer_leading", c, {"chamfer_leading_m": c * 1e-3}) for c in CHAMFERS_MM]
    variants += [("chamfer_trailing", c, {"chamfer_trailing_m": c * 1e-3}) for c in CHAMFERS_MM]
    variants += [("slot_centre", w, {"slot_width_m": w * 1e-3}) for w in SLOTS_MM]
    rows: list[list[Any]] = []
    table: dict[str, list[dict[str, Any]]] = {}
    print(
        "\n| geometry | unstable `mu`, homogeneous | with 1 % disc damping | "
        + " | ".join(f"random pads at {m:g}" for m in CHART_MUS)
        + " | at some `mu` in 0.05-0.6 |"
    )
    print("|---|---|---|" + "---|" * (len(CHART_MUS) + 1))
    for name, length, changes in variants:
        p = base.replace(**changes)
        ranges = unstable_ranges(p)
        ranges_damped = unstable_ranges(damped.replace(**changes))
        points = [sm.StudyPoint(mu=m, sigma_pa=500e6, patch_m=1.5e-3, n_samples=samples, seed=SEED) for m in FINE_MUS]
        fine = dict(zip(FINE_MUS, sm.run_studies(p, points), strict=True))
        results = [fine[m] for m in CHART_MUS]
        anywhere = _somewhere(list(fine.values()))
        for m, r in fine.items():
            rows.append([name, length, m, _fmt_ranges(ranges), _fmt_ranges(ranges_damped), *_row(r)])
        table.setdefault(name, []).append(
            {
                "length_mm": length,
                "ranges": ranges,
                "ranges_disc_damped": ranges_damped,
                "random": {f"{m:g}": [r.unstable, r.samples, *r.ci95] for m, r in zip(CHART_MUS, results, strict=True)},
                "random_somewhere": list(anywhere),
            }
        )
        cells = " | ".join(_pct(r) for r in results)
        print(
            f"| {name} {length:g} mm | {_fmt_ranges(ranges)} | {_fmt_ranges(ranges_damped)} | {cells} "
            f"| {_pct_counts(*anywhere)} |",
            flush=True,
        )
    header = [
        "geometry",
        "length_mm",
        "mu",
        "unstable_mu_homogeneous",
        "unstable_mu_disc_damped",
        "unstable",
        "samples",
        "fraction",
        "ci95_low",
        "ci95_high",
    ]
    _write_csv(out / "geometry_design_chart.csv", header, rows)

    labels = {
        "chamfer_leading": "leading chamfer",
        "chamfer_trailing": "trailing chamfer",
        "slot_centre": "centre slot",
    }
    fig, axes = plt.subplots(2, 3, figsize=(13, 7.4), sharex="col")
    for col, (name, label) in enumerate(labels.items()):
        a1, a2 = axes[0, col], axes[1, col]
        for entry in table[name]:
            for key, color, dx in (("ranges", "C0", -0.08), ("ranges_disc_damped", "C3", 0.08)):
                for lo, hi in entry[key]:
                    a1.plot([entry["length_mm"] + dx] * 2, [lo, hi], color=color, lw=4, solid_capstyle="butt")
        a1.plot([], [], color="C0", lw=4, label="undamped")
        a1.plot([], [], color="C3", lw=4, label="1 % disc damping")
        a1.set_ylim(0.0, 0.6)  # nothing is unstable from 0.6 to 1 (the ranges are searched up to 1)
        a1.set_title(f"{label}: homogeneous pad, unstable mu", fontsize=9)
        x = np.array([e["length_mm"] for e in table[name]])
        colors = plt.get_cmap("viridis")(np.linspace(0.0, 0.9, len(CHART_MUS)))
        series = [
            (f"mu = {m:g}", colors[i], "-", [e["random"][f"{m:g}"] for e in table[name]])
            for i, m in enumerate(CHART_MUS)
        ]
        series.append(("at some mu in 0.05-0.6", "k", "--", [e["random_somewhere"] for e in table[name]]))
        for label_mu, color, ls, values in series:
            v = np.array(values, dtype=float)
            f = v[:, 0] / v[:, 1]
            a2.errorbar(
                x, f, yerr=[f - v[:, 2], v[:, 3] - f], color=color, ls=ls, marker="o", ms=3, capsize=2, label=label_mu
            )
        a2.set_ylim(-0.03, 1.03)
        a2.set_title(f"{label}: random pads (500 MPa, 1.5 mm patches)", fontsize=9)
        a2.set_xlabel(f"{label} {'width' if name == 'slot_centre' else 'length'} (mm)")
        for a in (a1, a2):
            a.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("friction coefficient mu")
    axes[1, 0].set_ylabel(f"unstable fraction ({samples} samples, 95 %)")
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "geometry_design_chart.png", dpi=120)
    plt.close(fig)

    # scope: the plain pad and the 3 mm geometries over sigma, patch size and mu
    print(
        "\n| geometry | sigma (MPa) | patch (mm) | "
        + " | ".join(f"`mu` {m:g}" for m in SCOPE_MUS)
        + " | at some `mu` in 0.05-0.6 |"
    )
    print("|---|---|---|" + "---|" * (len(SCOPE_MUS) + 1))
    scope_rows: list[list[Any]] = []
    scope: dict[str, Any] = {}
    for gname, changes in SCOPE_GEOMETRIES:
        p = base.replace(**changes)
        for sigma, patch in SCOPE_FIELDS:
            points = [
                sm.StudyPoint(mu=m, sigma_pa=sigma * 1e6, patch_m=patch * 1e-3, n_samples=samples, seed=SEED)
                for m in FINE_MUS
            ]
            fine = dict(zip(FINE_MUS, sm.run_studies(p, points), strict=True))
            results = [fine[m] for m in SCOPE_MUS]
            anywhere = _somewhere(list(fine.values()))
            for m, r in fine.items():
                scope_rows.append([gname, sigma, patch, m, *_row(r)])
            scope[f"{gname}|{sigma:g}|{patch:g}"] = {
                "mus": list(SCOPE_MUS),
                "results": [[r.unstable, r.samples, *r.ci95] for r in results],
                "somewhere": list(anywhere),
            }
            print(
                f"| {gname} | {sigma:g} | {patch:g} | "
                + " | ".join(_pct(r) for r in results)
                + f" | {_pct_counts(*anywhere)} |",
                flush=True,
            )
    _write_csv(
        out / "geometry_scope.csv",
        ["geometry", "sigma_mpa", "patch_mm", "mu", "unstable", "samples", "fraction", "ci95_low", "ci95_high"],
        scope_rows,
    )

    # pressure maps with the removed zones hatched
    shown = [
        ("plain pad", {}),
        ("leading chamfer 3 mm", {"chamfer_leading_m": 3e-3}),
        ("centre slot 3 mm", {"slot_width_m": 3e-3}),
    ]
    fig, axes1 = plt.subplots(1, 3, figsize=(13, 3.6), layout="constrained")
    maps = [sm.analyse(base.replace(**c), mu=MU) for _, c in shown]
    vmax = max(a.equilibrium.max_pressure_pa for a in maps) / 1e6
    for ax, (title, changes), a in zip(axes1, shown, maps, strict=True):
        p = base.replace(**changes)
        extent = (0.0, p.pad_length_m * 1e3, 0.0, p.pad_width_m * 1e3)
        im = ax.imshow(a.equilibrium.pressure_pa / 1e6, origin="lower", extent=extent, aspect="auto", vmin=0, vmax=vmax)
        removed = ~p.spring_columns
        x_edges = np.arange(p.nx + 1) * p.dx_m * 1e3
        for j0, j1 in _runs(removed):
            ax.axvspan(x_edges[j0], x_edges[j1], facecolor="none", edgecolor="w", hatch="///", lw=0)
        ax.set_title(f"{title}\nmax {a.equilibrium.max_pressure_pa / 1e6:.2f} MPa, mu = {MU}", fontsize=10)
        ax.set_xlabel("x from the leading edge (mm)")
    axes1[0].set_ylabel("z (mm)")
    fig.colorbar(im, ax=axes1, label="contact pressure (MPa); hatched: no springs")
    fig.savefig(out / "geometry_pressure_maps.png", dpi=120)
    plt.close(fig)
    return {"samples": samples, "design_chart": table, "scope": scope}


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, stop)`` runs of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    edges = np.flatnonzero(np.diff(padded))
    return list(zip(edges[0::2].tolist(), edges[1::2].tolist(), strict=True))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the parts asked for and write their outputs to ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/figures/fields-geometry"), metavar="DIR")
    parser.add_argument("--samples", type=int, default=1000, help="samples per study point (default 1000)")
    parser.add_argument("--part", choices=("fields", "geometry", "all"), default="all")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"seed": SEED, "mu": MU}
    t0 = time.perf_counter()
    if args.part in ("geometry", "all"):
        summary["geometry"] = geometry_part(args.out, args.samples)
    if args.part in ("fields", "all"):
        summary["fields"] = fields_part(args.out, args.samples)
    summary["seconds"] = round(time.perf_counter() - t0, 1)
    (args.out / f"summary_{args.part}.json").write_text(json.dumps(summary, indent=1), encoding="utf-8")
    print(f"written to {args.out} in {summary['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
