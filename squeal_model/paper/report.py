"""The Markdown report of the reproduction: every target of spec section 8 with the run's facts."""

from __future__ import annotations

import datetime as _dt
import os
import platform
from collections.abc import Sequence

import numpy as np

from .. import __version__
from ..params import ModelParams
from ..results import Sweep
from .campaign import (
    MAP_SAMPLES,
    PATCH_GRID_MM,
    PATCH_SIGMAS_MPA,
    REFERENCE_MU,
    SIGMA_GRID_MPA,
    SIGMA_SWEEP_PATCH_MM,
    StudyCache,
)
from .targets import TargetResult, dispersion_diagnostic

__all__ = ["report_text"]


def _md(text: str) -> str:
    return text.replace("|", "\\|")


def _dispersion_section(params: ModelParams, cache: StudyCache) -> list[str]:
    """The frequency ranges at half the contact-stiffness spread (a diagnostic, not a target)."""
    rows = dispersion_diagnostic(params, studies=cache)
    out = [
        "",
        "## Frequency dispersion against the paper's (diagnostic, not a target)",
        "",
        "The paper's ranges at sigma = 1000 MPa, patch 1.5 mm are 4035–4387 Hz (tilt), 4286–4387 Hz (disc) and "
        "7568–7830 Hz (pad translation). The pad translation follows the total contact stiffness, so the width "
        "of its range measures how much that stiffness spreads (its standard deviation scales as sigma × patch "
        "edge). See docs/calibration.md.",
        "",
        "| sigma (MPa) | patch (mm) | tilt (Hz) | disc (Hz) | pad translation (Hz) | translation width / paper's "
        "| worst end vs paper |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ranges = " | ".join(f"{lo:.0f}–{hi:.0f}" for lo, hi in r.ranges_hz)
        out.append(
            f"| {r.sigma_mpa:g} | {r.patch_mm:g} | {ranges} | {r.translation_width_ratio:.2f} | "
            f"{r.worst_end_pct:.1f} % |"
        )
    return out


def report_text(
    *,
    params: ModelParams,
    preset: str | None,
    cache: StudyCache,
    targets: Sequence[TargetResult],
    timing: dict[str, float],
    files: Sequence[tuple[int, str, list[str]]],
    sweep_result: Sweep,
) -> str:
    """The text of ``report.md``: the targets with their deviation from the paper, the run, the files."""
    passed = sum(t.passed for t in targets)
    lines = [
        "# Reproduction of Magnier, Brunel & Dufrénoy (2014)",
        "",
        f"Made by `squeal reproduce` (squeal {__version__}) on {_dt.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}.",
        "",
        f"**{passed} of {len(targets)} targets of spec section 8 pass.**",
        "",
        "## Targets (spec section 8)",
        "",
        "| # | target | paper | ours | deviation from the paper | acceptance | result |",
        "|---|---|---|---|---|---|---|",
    ]
    for i, t in enumerate(targets, start=1):
        result = "pass" if t.passed else "**FAIL**"
        lines.append(
            f"| {i} | {_md(t.name)} | {_md(t.paper)} | {_md(t.ours)} | {_md(t.deviation)} | {_md(t.acceptance)} "
            f"| {result} |"
        )
    windows = ", ".join(f"{w.mu_start:.4f}–{w.mu_end:.4f} ({' + '.join(w.modes)})" for w in sweep_result.lock_in)
    lines += _dispersion_section(params, cache)
    lines += [
        "",
        "## Run",
        "",
        f"- parameters: {'preset `' + preset + '`' if preset else 'custom'} (values below)",
        f"- samples per study point: {cache.samples}; study points: {len(cache)}; "
        f"samples in total: {len(cache) * cache.samples}",
        f"- seed: every study point uses seed {cache.seed} (common random numbers across the grid); "
        f"pressure maps use `default_rng(SeedSequence(seed))` with seed {cache.seed} for the figure maps and "
        f"seeds {cache.seed}–{cache.seed + MAP_SAMPLES - 1} for the local-pressure target "
        f"(`squeal analyse --sigma-mpa S --patch-mm P --seed {cache.seed}` shows the same map)",
        f"- instability tolerance: growth rate > {cache.tolerance:g} |s|",
        f"- workers: {cache.workers}",
        f"- figure 5 grid: sigma = {', '.join(f'{s:g}' for s in SIGMA_GRID_MPA)} MPa at patch "
        f"{SIGMA_SWEEP_PATCH_MM:g} mm, mu = {REFERENCE_MU:g}",
        f"- figures 8 and 10 grid: patch = {', '.join(f'{p:g}' for p in PATCH_GRID_MM)} mm for sigma = "
        f"{', '.join(f'{s:g}' for s in PATCH_SIGMAS_MPA)} MPa at mu = 0.3, 0.2, 0.6",
        f"- figure 3 sweep: mu = 0.1 to 1 step 0.01; lock-in windows: {windows or 'none'}",
        f"- machine: {platform.platform()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
        f"numpy {np.__version__}",
        "",
        "## Timing",
        "",
        "| phase | seconds |",
        "|---|---|",
        *(f"| {name} | {seconds:.2f} |" for name, seconds in timing.items()),
        "",
        "Wall-clock seconds; the CPU row is the processor time of this process and its workers "
        "(less sensitive than wall time to other load on the machine).",
        "",
        "## Files",
        "",
        "| figure | content | files |",
        "|---|---|---|",
        *(f"| {n} | {_md(what)} | {', '.join(f'`{f}`' for f in names)} |" for n, what, names in files),
        "",
        "## Model parameters (SI units)",
        "",
        "| name | value |",
        "|---|---|",
        *(f"| `{k}` | {v:.6g} |" for k, v in params.to_dict().items()),
        "",
    ]
    return "\n".join(lines)
