"""Figures and numbers of docs/damping-and-sensitivity.md (spec sections 10 and 13).

Run: .venv/bin/python scripts/damping_sensitivity_figures.py [--out docs/figures]

Writes
- ``damping-mu-sweep.png``: the largest growth rate of the homogeneous ``paper`` pad over
  ``mu`` for several damping distributions, and prints each distribution's unstable range;
- ``sensitivity-mu0.25/`` and ``sensitivity-mu0.3/``: ``squeal sensitivity --mu M --out DIR``
  (the profile over ``x`` above the pressure map, and its CSV);
- (printed, a Markdown table) the lock-in window and quantity of the homogeneous pad with a
  leading or trailing chamfer (spec section 12), exactly and to first order from the profile.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import squeal_model as sm
from squeal_model.cli import main as squeal

DISTRIBUTIONS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("undamped", (0.0, 0.0, 0.0)),
    ("disc 1 %", (0.01, 0.0, 0.0)),
    ("pad translation 1 %", (0.0, 0.01, 0.0)),
    ("pad tilt 1 %", (0.0, 0.0, 0.01)),
    ("all three 1 %", (0.01, 0.01, 0.01)),
    ("all three 2 %", (0.02, 0.02, 0.02)),
)
CHAMFERS_MM = (0.5, 1.0, 2.0, 3.0)


def _damped(params: sm.ModelParams, ratios: tuple[float, float, float]) -> sm.ModelParams:
    zd, zp, zt = ratios
    return params.replace(disc_damping_ratio=zd, pad_damping_ratio=zp, tilt_damping_ratio=zt)


def _runs(mus: np.ndarray, flags: np.ndarray) -> list[tuple[float, float]]:
    idx = np.flatnonzero(flags)
    if idx.size == 0:
        return []
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts, ends = np.r_[idx[0], idx[breaks + 1]], np.r_[idx[breaks], idx[-1]]
    return [(float(mus[a]), float(mus[b])) for a, b in zip(starts, ends, strict=True)]


DOFS = ("disc", "pad translation", "pad tilt")


def damping_sweep(params: sm.ModelParams, out: Path) -> None:
    """Draw ``damping-mu-sweep.png`` and print each damping distribution's unstable ranges.

    For every range it prints the unstable mode at the range's first ``mu``: its frequency and
    the DOF with the largest kinetic-energy share, and the largest growth rate over the range.
    """
    mus = sm.mu_grid(0.0, 1.0, 0.001)
    k = np.broadcast_to(sm.column_stiffness(params, sm.homogeneous_field(params)), (mus.size, params.nx))
    fig = Figure(figsize=(7.5, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    print(
        "| damping | unstable for `mu` in (step 0.001) | unstable mode at the range's start "
        "| largest growth rate in the range (1/s) | growth rate at `mu` = 0.2 / 0.3 (1/s) |"
    )
    print("|---|---|---|---|---|")
    for (label, ratios), style in zip(DISTRIBUTIONS, ("-", "-", "--", ":", "-", "-"), strict=True):
        p = _damped(params, ratios)
        modes = sm.complex_modes_batch(p, sm.solve_equilibrium_batch(p, k, mus).stiffness, vectors=True)
        assert modes.participation is not None
        growth = modes.growth_rate_per_s.max(axis=1)
        runs = _runs(mus, modes.system_unstable)
        ranges, onsets, peaks = [], [], []
        for a, b in runs:
            ia, ib = round(a / 0.001), round(b / 0.001)
            ranges.append(f"{a:.3f}" if a == b else f"{a:.3f}-{b:.3f}")
            m = int(np.flatnonzero(modes.unstable[ia])[0])
            dof = DOFS[int(np.argmax(modes.participation[ia, :, m]))]
            share = float(np.max(modes.participation[ia, :, m]))
            onsets.append(f"{modes.frequency_hz[ia, m]:.0f} Hz, {dof} ({100 * share:.0f} %)")
            peaks.append(f"{growth[ia : ib + 1].max():.1f}")
        g = {m: growth[round(m / 0.001)] for m in (0.2, 0.3)}
        print(
            f"| {label} | {', '.join(ranges) or 'none'} | {'; '.join(onsets) or '-'} | {', '.join(peaks) or '-'} "
            f"| {g[0.2]:.2f} / {g[0.3]:.1f} |"
        )
        ax.plot(mus, growth, style, label=label, linewidth=1.4)
    ax.axhline(0.0, color="0.5", linewidth=0.8)
    ax.set_yscale("symlog", linthresh=1.0)
    ax.set_xlabel("friction coefficient mu")
    ax.set_ylabel("largest growth rate Re s (1/s, symlog)")
    ax.set_title("paper preset, homogeneous pad: growth rate vs mu for several damping ratios", fontsize=10)
    ax.legend(fontsize=8, loc="lower right")
    fig.savefig(out / "damping-mu-sweep.png", dpi=120)


def profiles(out: Path) -> None:
    """Run ``squeal sensitivity --mu M --out DIR`` for the paper preset at mu = 0.25 and 0.3."""
    for mu in ("0.25", "0.3"):
        code = squeal(["sensitivity", "--mu", mu, "--out", str(out / f"sensitivity-mu{mu}")])
        if code:
            raise SystemExit(code)


def chamfers(params: sm.ModelParams) -> None:
    """Chamfers (spec section 12): the exact lock-in window and ``Q``, and the profile's first-order ``Q``."""
    mus = sm.mu_grid(0.1, 0.6, 0.001)
    base = {mu: sm.sensitivity(params, mu=mu) for mu in (0.25, 0.3)}
    q_cols = " | ".join(f"Q at mu = {mu:g}: exact / first order" for mu in base)
    print(f"| chamfer | lock-in window (step 0.001) | {q_cols} |")
    print("|---|---|---|---|")
    for edge in ("none", "leading", "trailing"):
        for c_mm in (0.0,) if edge == "none" else CHAMFERS_MM:
            p = params.replace(**({} if edge == "none" else {f"chamfer_{edge}_m": c_mm * 1e-3}))
            cut = ~p.spring_columns
            k = np.broadcast_to(sm.column_stiffness(p, sm.homogeneous_field(p)), (mus.size, p.nx))
            modes = sm.complex_modes_batch(p, sm.solve_equilibrium_batch(p, k, mus).stiffness)
            window = ", ".join(f"{a:.3f}-{b:.3f}" for a, b in _runs(mus, modes.system_unstable)) or "none"
            cells = []
            for mu, b in base.items():
                s = sm.sensitivity(p, mu=mu, pair=b.pair)
                first = b.value - params.young_modulus_pa * float(np.sum(b.column_sensitivity_per_pa[cut]))

                def fmt(kind: str, value: float) -> str:
                    return f"{value:.0f} 1/s" if kind == "growth_rate" else f"gap {value:.0f} Hz"

                cells.append(f"{fmt(s.quantity, s.value)} / {fmt(b.quantity, first)}")
            label = "none" if edge == "none" else f"{edge} {c_mm:g} mm ({int(cut.sum())} columns)"
            print(f"| {label} | {window} | {cells[0]} | {cells[1]} |")


def main() -> int:
    """Make every figure and print the numbers of the page."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=Path("docs/figures"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    params = sm.make_params("paper")
    damping_sweep(params, args.out)
    profiles(args.out)
    chamfers(params)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
