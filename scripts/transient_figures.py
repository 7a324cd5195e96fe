"""Figures and numbers of docs/transient.md (spec section 15).

Run: .venv/bin/python scripts/transient_figures.py [--out docs/figures] [--samples 1000]

Writes
- ``transient-paper.png``: the ``paper`` pad's transient at ``mu`` 0.25, 0.3 and 0.31 (disc
  displacement and its envelope, contact length), 40 ms from the default 1e-9 m perturbation;
- ``transient-growth.png`` and ``transient-growth.csv``: over the lock-in window, the modes'
  growth rate against the envelope's, fitted from 1e-13 m (linear phase) and 1e-9 m (the
  spec's band), and the first peak's velocity;
- ``transient-study.png`` and ``transient-study.csv``: over the random fields of fig. 8
  (sigma 300 / 500 / 1000 MPa, several patch sizes, ``--samples`` per point, ``mu = 0.3``,
  seed 1), the unstable fraction of the modes against the audible fraction of the transients
  (peak disc velocity above 1e-3 m/s, each sample to its first peak or 200 ms), with 95 %
  Wilson intervals, and the median peak velocity of the unstable samples;
- (printed) the same as Markdown tables.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm
from squeal_model.montecarlo import run_transient_study

SIGMAS_MPA = (300.0, 500.0, 1000.0)
PATCHES_MM = (0.01, 0.1, 0.5, 1.5, 5.0)


def paper_transients(params: sm.ModelParams, out: Path) -> None:
    """``transient-paper.png`` and its table: mu 0.25, 0.3, 0.31 over 40 ms."""
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3, sharex=True, height_ratios=(1.4, 1.0))
    print(
        "| mu | modes' growth (1/s) | envelope growth (1/s) | first peak (m) | at (ms) | peak velocity (m/s) "
        "| fewest columns |"
    )
    print("|---|---|---|---|---|---|---|")
    for col, mu in enumerate((0.25, 0.3, 0.31)):
        r = sm.transient(params, mu=mu, duration_s=0.04, name_branch=False)
        top, bottom = axes[0, col], axes[1, col]
        t_ms = r.t_s * 1e3
        top.plot(t_ms, (r.q[:, 0] - r.y_d_eq_m) * 1e9, color="C0", linewidth=0.3)
        top.plot(r.extreme_t_s * 1e3, r.envelope_m * 1e9, color="C3", linewidth=0.9)
        top.set_title(f"mu = {mu:g}", fontsize=10)
        bottom.plot(t_ms, r.contact_length_m * 1e3, color="C2", linewidth=0.5)
        bottom.set_xlabel("time (ms)")
        fit = "-" if r.growth_rate_fit_per_s is None else f"{r.growth_rate_fit_per_s:.1f}"
        print(
            f"| {mu:g} | {r.cea_growth_rate_per_s:.1f} | {fit} | {r.first_peak_disc_displacement_m:.4g} | "
            f"{r.first_peak_time_s * 1e3:.2f} | {r.peak_disc_velocity_m_per_s:.3g} | {r.min_contact_columns} |"
        )
    axes[0, 0].set_ylabel("y_d - y_d,eq (nm)")
    axes[1, 0].set_ylabel("contact length (mm)")
    fig.savefig(out / "transient-paper.png", dpi=120)


def growth_over_window(params: sm.ModelParams, out: Path) -> None:
    """``transient-growth.png/.csv``: envelope growth against the modes over the lock-in window."""
    mus = np.round(np.arange(0.2790, 0.3101, 0.0005), 4)
    rows = []
    for mu in mus:
        small = sm.transient(
            params, mu=float(mu), duration_s=0.3, perturbation_m=1e-13, stop_at_first_peak=True, name_branch=False
        )
        default = sm.transient(params, mu=float(mu), duration_s=0.3, stop_at_first_peak=True, name_branch=False)
        rows.append(
            {
                "mu": float(mu),
                "cea_growth_rate_per_s": small.cea_growth_rate_per_s,
                "linear_fit_1e-13_per_s": small.linear_growth_rate_fit_per_s,
                "fit_1e-9_per_s": default.growth_rate_fit_per_s,
                "first_peak_1e-9_m": default.first_peak_disc_displacement_m,
                "peak_velocity_1e-9_m_per_s": default.peak_disc_velocity_m_per_s,
                "saturated_1e-9": default.stopped_at_first_peak,
            }
        )
    with (out / "transient-growth.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fig = Figure(figsize=(7.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1, sharex=True)

    def col(name: str) -> np.ndarray:
        return np.array([np.nan if r[name] is None else r[name] for r in rows], dtype=float)

    top.plot(mus, col("cea_growth_rate_per_s"), "k-", label="modes (largest growth rate)")
    top.plot(mus, col("linear_fit_1e-13_per_s"), "o", color="C0", ms=4, label="envelope, 1e-13 m (linear phase)")
    top.plot(mus, col("fit_1e-9_per_s"), "s", color="C3", ms=4, mfc="none", label="envelope, 1e-9 m (spec band)")
    top.set_ylabel("growth rate (1/s)")
    top.legend(fontsize=8)
    bottom.semilogy(mus, col("peak_velocity_1e-9_m_per_s"), "o-", color="C1", ms=3)
    bottom.axhline(1e-3, color="0.5", linestyle="--", linewidth=0.8)
    bottom.set_ylabel("peak disc velocity (m/s)")
    bottom.set_xlabel("mu")
    fig.savefig(out / "transient-growth.png", dpi=120)
    print("| mu | modes (1/s) | envelope 1e-13 m (1/s) | envelope 1e-9 m (1/s) | peak velocity (m/s) |")
    print("|---|---|---|---|---|")
    for r in rows[::4]:
        lin = "-" if r["linear_fit_1e-13_per_s"] is None else f"{r['linear_fit_1e-13_per_s']:.1f}"
        fit = "-" if r["fit_1e-9_per_s"] is None else f"{r['fit_1e-9_per_s']:.1f}"
        print(
            f"| {r['mu']:.4f} | {r['cea_growth_rate_per_s']:.1f} | {lin} | {fit} | "
            f"{r['peak_velocity_1e-9_m_per_s']:.3g} |"
        )


def random_fields(params: sm.ModelParams, out: Path, samples: int) -> None:
    """``transient-study.png/.csv``: unstable against audible fractions over fig. 8's fields."""
    rows = []
    for sigma in SIGMAS_MPA:
        for patch in PATCHES_MM:
            point = sm.StudyPoint(mu=0.3, sigma_pa=sigma * 1e6, patch_m=patch * 1e-3, n_samples=samples, seed=1)
            t0 = time.perf_counter()
            r = run_transient_study(params, point, max_duration_s=0.2)
            d = r.to_dict()
            t = d["transient"]
            pv = t["unstable_peak_velocity_m_per_s"] or {}
            rows.append(
                {
                    "sigma_mpa": sigma,
                    "patch_mm": patch,
                    "samples": d["samples"],
                    "unstable": d["unstable"],
                    "unstable_lo": d["ci95"][0],
                    "unstable_hi": d["ci95"][1],
                    "audible": t["audible"],
                    "audible_lo": t["audible_ci95"][0],
                    "audible_hi": t["audible_ci95"][1],
                    "unstable_quiet": t["unstable_quiet"],
                    "unstable_unsaturated": t["unstable_unsaturated"],
                    "stable_audible": t["stable_audible"],
                    "unstable_peak_velocity_p05": pv.get("p05"),
                    "unstable_peak_velocity_p50": pv.get("p50"),
                    "unstable_peak_velocity_p95": pv.get("p95"),
                    "seconds": time.perf_counter() - t0,
                }
            )
            print(f"  sigma {sigma:g} MPa, patch {patch:g} mm: {rows[-1]}", file=sys.stderr)
    with (out / "transient-study.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fig = Figure(figsize=(9.0, 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    for i, sigma in enumerate(SIGMAS_MPA):
        sel = [r for r in rows if r["sigma_mpa"] == sigma]
        p = np.array([r["patch_mm"] for r in sel])
        n = np.array([r["samples"] for r in sel], dtype=float)
        for key, style in (("unstable", "-"), ("audible", "--")):
            frac = np.array([r[key] for r in sel]) / n
            lo = frac - np.array([r[f"{key}_lo"] for r in sel])
            hi = np.array([r[f"{key}_hi"] for r in sel]) - frac
            left.errorbar(
                p, 100 * frac, yerr=100 * np.vstack([lo, hi]), fmt="o" + style, color=f"C{i}", ms=3, capsize=2,
                label=f"{key}, {sigma:g} MPa",
            )  # fmt: skip
        med = np.array([np.nan if r["unstable_peak_velocity_p50"] is None else r["unstable_peak_velocity_p50"]
                        for r in sel])  # fmt: skip
        right.semilogx(p, med * 1e3, "o-", color=f"C{i}", ms=3, label=f"{sigma:g} MPa")
    left.set_xscale("log")
    left.set_xlabel("patch size (mm)")
    left.set_ylabel("samples (%)")
    left.legend(fontsize=7)
    left.set_title("modes unstable (solid) vs transient audible (dashed)", fontsize=9)
    right.set_xlabel("patch size (mm)")
    right.set_ylabel("median peak disc velocity, unstable samples (mm/s)")
    right.legend(fontsize=7)
    fig.savefig(out / "transient-study.png", dpi=120)
    study_table(rows)


def study_table(rows: list[dict[str, float]]) -> None:
    """Print the random-field table (also from ``transient-study.csv`` with ``--table``)."""
    print(
        "| sigma (MPa) | patch (mm) | unstable (modes) | audible (transient) | unstable but quiet "
        "(of unstable) | stable but audible (of stable) | unsaturated | median peak velocity, unstable (mm/s) |"
    )
    print("|---|---|---|---|---|---|---|---|")

    def share(k: int, n: int) -> str:
        if n == 0:
            return "-"
        lo, hi = sm.wilson_interval(k, n)
        return f"{k} ({100 * k / n:.1f} %, {100 * lo:.1f}-{100 * hi:.1f})"

    for r in rows:
        n = int(r["samples"])
        unstable = int(r["unstable"])
        med = r["unstable_peak_velocity_p50"]
        print(
            f"| {r['sigma_mpa']:g} | {r['patch_mm']:g} | {100 * unstable / n:.1f} % "
            f"({100 * r['unstable_lo']:.1f}-{100 * r['unstable_hi']:.1f}) | {100 * r['audible'] / n:.1f} % "
            f"({100 * r['audible_lo']:.1f}-{100 * r['audible_hi']:.1f}) | "
            f"{share(int(r['unstable_quiet']), unstable)} | "
            f"{share(int(r['stable_audible']), n - unstable)} | {int(r['unstable_unsaturated'])} | "
            f"{'-' if med in (None, '') else f'{float(med) * 1e3:.2f}'} |"
        )


def explain(params: sm.ModelParams, samples: int) -> None:
    """Print why samples of the sigma 500 MPa / 1.5 mm point disagree with their modes (``--explain``).

    For each sample the modes call stable but whose transient is audible: the growth rate of
    the contact run one column longer and one column shorter, and when the first column
    changed state; for the unstable but quiet ones, the modes' growth rate.
    """
    from squeal_model.contact import solve_equilibrium_batch
    from squeal_model.montecarlo import _column_draws
    from squeal_model.transient import TransientSystem

    point = sm.StudyPoint(mu=0.3, sigma_pa=500e6, patch_m=1.5e-3, n_samples=samples, seed=1)
    r = run_transient_study(params, point, max_duration_s=0.2)
    unstable, audible = r.modal.unstable_mask, r.audible_mask
    k = _column_draws(point.sampler(params), point.seed, 0, samples)
    eq = solve_equilibrium_batch(params, k, 0.3)
    growth = r.modal.growth_rate_per_s.max(axis=1)
    print(f"stable but audible: {int((audible & ~unstable).sum())} of {samples}")
    print("| sample | columns in contact | growth one column shorter (1/s) | one longer (1/s) | first kink (ms) |")
    print("|---|---|---|---|---|")
    for i in np.flatnonzero(audible & ~unstable):
        system = TransientSystem(params, k[i])
        lo, hi = int(eq.start[i]), int(eq.stop[i])
        rates = [
            float(sm.complex_modes_batch(params, system.stiffness(lo, h, 0.3)[None]).growth_rate_per_s.max())
            for h in (hi - 1, hi + 1)
        ]
        one = sm.transient(params, mu=0.3, column_stiffness=k[i], duration_s=0.01, name_branch=False)
        kink = "-" if one.first_kink_time_s is None else f"{one.first_kink_time_s * 1e3:.3f}"
        print(f"| {i} | {hi - lo} | {rates[0]:.1f} | {rates[1]:.1f} | {kink} |")
    quiet = unstable & r.saturated & ~audible
    print(
        f"unstable but quiet: {int(quiet.sum())}; their modes' growth rates (1/s): "
        f"{np.array2string(np.sort(growth[quiet]), precision=1)}; median of the unstable audible ones: "
        f"{np.median(growth[unstable & audible]):.1f}"
    )


def main() -> int:
    """Make every figure and table of docs/transient.md."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--skip-study", action="store_true")
    parser.add_argument("--table", action="store_true", help="only print the study table of transient-study.csv")
    parser.add_argument("--explain", action="store_true", help="only explain the disagreements of one study point")
    args = parser.parse_args()
    if args.explain:
        explain(sm.make_params("paper"), args.samples)
        return 0
    if args.table:
        with (args.out / "transient-study.csv").open() as f:
            study_table(
                [
                    {k: (float(v) if v not in ("", "None") else None) for k, v in row.items()}
                    for row in csv.DictReader(f)
                ]
            )
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    params = sm.make_params("paper")
    paper_transients(params, args.out)
    growth_over_window(params, args.out)
    if not args.skip_study:
        random_fields(params, args.out, args.samples)
    return 0


if __name__ == "__main__":
    sys.exit(main())
