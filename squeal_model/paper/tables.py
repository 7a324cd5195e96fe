"""The CSV files of the reproduction: the data behind every figure (spec section 9).

Plain comma-separated text with one header row (pressure maps: ``#`` comment lines,
then the ``(nz, nx)`` grid in MPa). Numbers carry 10 significant digits; booleans are
``1``/``0``. Writing errors propagate as :class:`OSError`; :func:`squeal_model.paper.reproduce`
reports them as :class:`~squeal_model.errors.OutputError`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..modes import DOF_NAMES
from ..params import ModelParams
from ..results import Sweep
from .campaign import FIG7_SIGMAS_MPA, REFERENCE_MU, SIGMA_SWEEP_PATCH_MM, StudyCache, StudyKey
from .figures import PressureMap

__all__ = [
    "FIG7_COLUMNS",
    "LOCK_IN_COLUMNS",
    "STUDY_COLUMNS",
    "SWEEP_COLUMNS",
    "fig7_rows",
    "lock_in_rows",
    "study_rows",
    "sweep_rows",
    "write_csv",
    "write_map_csv",
]

#: Columns of the study CSV files (figures 5, 8, 10).
STUDY_COLUMNS: tuple[str, ...] = (
    "mu",
    "sigma_mpa",
    "patch_mm",
    "samples",
    "seed",
    "unstable",
    "unstable_fraction",
    "ci95_low",
    "ci95_high",
    *(f"mode{k}_{s}_hz" for k in (1, 2, 3) for s in ("min", "mean", "max")),
)

#: Columns of ``fig3_lock_in.csv``.
LOCK_IN_COLUMNS: tuple[str, ...] = ("mu_start", "mu_end", "modes", "open_start", "open_end")


def write_csv(path: Path, columns: Sequence[str], rows: np.ndarray | list[list[object]]) -> None:
    """Write ``rows`` under the header ``columns`` (raises OSError)."""
    lines = [",".join(columns)]
    lines += [",".join(_fmt(v) for v in row) for row in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _fmt(v: object) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return f"{float(v) + 0.0:.10g}"  # + 0.0 turns -0.0 into 0.0
    text = str(v)
    return f'"{text}"' if "," in text else text


def write_map_csv(path: Path, params: ModelParams, m: PressureMap) -> None:
    """Write one pressure map (MPa) with a header saying its condition and layout (raises OSError)."""
    header = (
        f"# pressure (MPa), sigma = {m.sigma_mpa:g} MPa, patch {m.patch_mm:g} mm, mu = {m.analysis.mu:g}\n"
        f"# {params.nz} rows along z (row 0 at z = 0), {params.nx} columns along x (column 0 at the leading edge);"
        f" cells {params.dx_m * 1e3:g} x {params.dz_m * 1e3:g} mm\n"
    )
    with path.open("w", encoding="utf-8") as fh:
        fh.write(header)
        np.savetxt(fh, m.analysis.equilibrium.pressure_pa / 1e6 + 0.0, fmt="%.6g", delimiter=",")


def study_rows(cache: StudyCache, keys: Sequence[StudyKey]) -> list[list[object]]:
    """Rows of :data:`STUDY_COLUMNS` for study conditions ``keys``."""
    rows: list[list[object]] = []
    for key, r in zip(keys, cache.results(keys), strict=True):
        stats = [v for m in r.modes for v in (m.min, m.mean, m.max)]
        rows.append([*key, r.samples, cache.seed, r.unstable, r.unstable_fraction, *r.ci95, *stats])
    return rows


def lock_in_rows(s: Sweep) -> list[list[object]]:
    """Rows of :data:`LOCK_IN_COLUMNS`: one per lock-in window."""
    return [[w.mu_start, w.mu_end, "+".join(w.modes), w.open_start, w.open_end] for w in s.lock_in]


#: Columns of ``fig3_modes.csv``: one row per friction coefficient of the sweep.
SWEEP_COLUMNS: tuple[str, ...] = (
    "mu",
    "unstable",
    "normal_force_n",
    "contact_length_mm",
    "max_pressure_mpa",
    *(
        f"mode{k}_{q}"
        for k in (1, 2, 3)
        for q in ("frequency_hz", "growth_rate_per_s", "unstable", "disc", "pad_translation", "pad_tilt")
    ),
    *(f"branch_{name}_{q}" for name in DOF_NAMES for q in ("frequency_hz", "growth_rate_per_s")),
)


def sweep_rows(s: Sweep) -> list[list[object]]:
    """Rows of :data:`SWEEP_COLUMNS`."""
    rows: list[list[object]] = []
    branches = [(s.branch(n, s.frequency_hz), s.branch(n, s.growth_rate_per_s)) for n in DOF_NAMES]
    for i, p in enumerate(s.points):
        row: list[object] = [
            p.mu,
            p.unstable,
            p.normal_force_n,
            p.contact_length_m * 1e3,
            p.max_pressure_pa / 1e6,
        ]
        for m in p.modes:
            part = m.participation
            row += [m.frequency_hz, m.growth_rate_per_s, m.unstable, part["disc"], part["pad_translation"]]
            row.append(part["pad_tilt"])
        for f, g in branches:
            row += [f[i], g[i]]
        rows.append(row)
    return rows


#: Columns of ``fig7_frequencies.csv``: one row per sample.
FIG7_COLUMNS: tuple[str, ...] = (
    "sigma_mpa",
    "patch_mm",
    "sample",
    "unstable",
    *(f"mode{k}_frequency_hz" for k in (1, 2, 3)),
    *(f"mode{k}_growth_rate_per_s" for k in (1, 2, 3)),
)


def fig7_rows(cache: StudyCache) -> list[list[object]]:
    """Rows of :data:`FIG7_COLUMNS` for every sample of the figure 7 conditions."""
    rows: list[list[object]] = []
    for s in FIG7_SIGMAS_MPA:
        r = cache.result(REFERENCE_MU, s, SIGMA_SWEEP_PATCH_MM)
        for i in range(r.samples):
            rows.append(
                [s, SIGMA_SWEEP_PATCH_MM, i, bool(r.unstable_mask[i]), *r.frequency_hz[i], *r.growth_rate_per_s[i]]
            )
    return rows
