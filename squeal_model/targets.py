"""The paper's validation targets (spec section 8) as computations.

Each ``*_targets`` function evaluates one group of targets of spec section 8 and
returns :class:`TargetResult` objects: the paper's value, ours, the acceptance
rule and whether it holds. The homogeneous groups take an optional precomputed
:class:`~squeal_model.results.Analysis` (``mu = 0.3``) or
:class:`~squeal_model.results.Sweep` (``mu = 0.1 .. 1``); the Monte-Carlo
groups read their study points from a :class:`StudyCache`, which computes each
``(mu, sigma, patch)`` point once, so that :func:`squeal_model.reproduce.reproduce`
evaluates the targets on the very study results behind its figures.

The study grids of the figures live here too (:data:`SIGMA_GRID_MPA`,
:data:`PATCH_GRID_MM`, :data:`PATCH_SIGMAS_MPA`), because the targets are read
off them. Every study point uses the same seed (:data:`DEFAULT_SEED` unless
told otherwise): common random numbers, so that neighbouring points of a curve
differ by the physics rather than by sampling noise. Single-sample pressure
maps use ``numpy.random.default_rng(numpy.random.SeedSequence(seed))``, the
convention of ``squeal analyse --sigma-mpa S --patch-mm P --seed N``.

The module only computes: no files, no printing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from .analysis import analyse, mu_grid, sweep
from .errors import InvalidParameterError
from .fields import sample_cell_modulus
from .modes import DEFAULT_INSTABILITY_TOLERANCE
from .montecarlo import StudyPoint, run_study
from .params import ModelParams
from .results import Analysis, StudyResult, Sweep

__all__ = [
    "DEFAULT_SAMPLES",
    "DEFAULT_SEED",
    "DISPERSION_CONDITIONS_MPA_MM",
    "MAP_SAMPLES",
    "PATCH_GRID_MM",
    "PATCH_SIGMAS_MPA",
    "REFERENCE_MU",
    "SIGMA_GRID_MPA",
    "SIGMA_SWEEP_PATCH_MM",
    "DispersionRow",
    "StudyCache",
    "StudyKey",
    "TargetResult",
    "all_targets",
    "campaign_keys",
    "dispersion_diagnostic",
    "homogeneous_analysis",
    "homogeneous_frequency_targets",
    "homogeneous_pressure_targets",
    "homogeneous_stability_targets",
    "homogeneous_sweep",
    "local_pressure_targets",
    "mu06_targets",
    "patch_size_targets",
    "patch_sweep_keys",
    "pressure_map",
    "sigma1000_frequency_targets",
    "sigma_sweep_keys",
    "sigma_sweep_targets",
    "small_patch_pressure_targets",
    "tilt_trend_targets",
]

#: Friction coefficient of the paper's reference case.
REFERENCE_MU = 0.3
#: Samples per study point (the paper's 1000 random tests).
DEFAULT_SAMPLES = 1000
#: Seed of every study point and first seed of the pressure maps.
DEFAULT_SEED = 2014
#: Number of seeded single-sample pressure maps behind the local-pressure target.
MAP_SAMPLES = 20
#: Figure 5: standard deviations (MPa), a preferred-number series, roughly logarithmic from 1 to 1000 MPa.
SIGMA_GRID_MPA: tuple[float, ...] = (
    1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 40.0,
    50.0, 60.0, 70.0, 100.0, 150.0, 200.0, 300.0, 500.0, 700.0, 1000.0,
)  # fmt: skip
#: Patch edge of the figure 5 sweep (mm).
SIGMA_SWEEP_PATCH_MM = 1.5
#: Figures 8 and 10: patch edges (mm), roughly logarithmic from 1 um to 5 mm.
PATCH_GRID_MM: tuple[float, ...] = (
    0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0,
)  # fmt: skip
#: Figures 8 and 10: the paper's standard deviations (MPa).
PATCH_SIGMAS_MPA: tuple[float, ...] = (3.0, 50.0, 100.0, 300.0, 500.0, 700.0, 1000.0)

_SWEEP_MU = (0.1, 1.0, 0.01)

#: A study condition ``(mu, sigma_mpa, patch_mm)``.
StudyKey = tuple[float, float, float]


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetResult:
    """One validation target of spec section 8.

    Attributes
    ----------
    name
        What is checked.
    paper
        The paper's value or statement.
    ours
        Our value, formatted with its unit.
    acceptance
        The rule that decides ``passed``.
    passed
        Whether our value meets the acceptance.
    """

    name: str
    paper: str
    ours: str
    acceptance: str
    passed: bool

    def to_dict(self) -> dict[str, object]:
        """JSON-ready mapping."""
        return {
            "name": self.name,
            "paper": self.paper,
            "ours": self.ours,
            "acceptance": self.acceptance,
            "passed": self.passed,
        }


# -- study points ------------------------------------------------------------------------


def _key(mu: float, sigma_mpa: float, patch_mm: float) -> StudyKey:
    return (round(float(mu), 9), round(float(sigma_mpa), 9), round(float(patch_mm), 12))


def sigma_sweep_keys(mu: float = REFERENCE_MU, patch_mm: float = SIGMA_SWEEP_PATCH_MM) -> list[StudyKey]:
    """Study conditions of figure 5: every sigma of :data:`SIGMA_GRID_MPA` at one patch size."""
    return [_key(mu, s, patch_mm) for s in SIGMA_GRID_MPA]


def patch_sweep_keys(mu: float) -> list[StudyKey]:
    """Study conditions of figures 8 and 10: :data:`PATCH_SIGMAS_MPA` x :data:`PATCH_GRID_MM` at one ``mu``."""
    return [_key(mu, s, p) for s in PATCH_SIGMAS_MPA for p in PATCH_GRID_MM]


def campaign_keys() -> list[StudyKey]:
    """All study conditions of figures 5, 8 and 10 (which include every study-based target), each once."""
    keys = sigma_sweep_keys() + patch_sweep_keys(REFERENCE_MU) + patch_sweep_keys(0.2) + patch_sweep_keys(0.6)
    return list(dict.fromkeys(keys))


def _run_point(params: ModelParams, point: StudyPoint, tolerance: float) -> StudyResult:
    return run_study(params, point, tolerance=tolerance)


class StudyCache:
    """Monte-Carlo results of study conditions, each computed once.

    Parameters
    ----------
    params
        Model parameters.
    samples
        Samples per study point.
    seed
        Seed of every study point (common random numbers).
    tolerance
        Instability tolerance of spec section 4.
    workers
        Processes over which :meth:`compute` spreads the study points (``1``: this
        process). The results do not depend on it.
    """

    def __init__(
        self,
        params: ModelParams,
        *,
        samples: int = DEFAULT_SAMPLES,
        seed: int = DEFAULT_SEED,
        tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
        workers: int = 1,
    ) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InvalidParameterError("workers", f"must be a positive integer, got {workers!r}")
        self.params = params
        self.samples = samples
        self.seed = seed
        self.tolerance = tolerance
        self.workers = workers
        self._results: dict[StudyKey, StudyResult] = {}
        # validate samples and seed now rather than at the first study
        self.point(REFERENCE_MU, 0.0, 1.0).validate(params)

    def point(self, mu: float, sigma_mpa: float, patch_mm: float) -> StudyPoint:
        """The study point of a condition (SI units, this cache's samples and seed)."""
        return StudyPoint(
            mu=float(mu),
            sigma_pa=float(sigma_mpa) * 1e6,
            patch_m=float(patch_mm) * 1e-3,
            n_samples=self.samples,
            seed=self.seed,
        )

    def __len__(self) -> int:
        return len(self._results)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, tuple) and len(key) == 3 and _key(*key) in self._results

    def compute(self, keys: Iterable[StudyKey], *, progress: Callable[[int, int], None] | None = None) -> None:
        """Compute the conditions ``(mu, sigma_mpa, patch_mm)`` not yet known.

        ``progress(done, total)`` is called after each point, counting the missing points only.
        """
        missing = [k for k in dict.fromkeys(_key(*k) for k in keys) if k not in self._results]
        points = [self.point(*k) for k in missing]
        for p in points:
            p.validate(self.params)
        total = len(missing)
        if self.workers == 1 or total <= 1:
            for done, (key, point) in enumerate(zip(missing, points, strict=True), start=1):
                self._results[key] = _run_point(self.params, point, self.tolerance)
                if progress is not None:
                    progress(done, total)
            return
        with ProcessPoolExecutor(max_workers=min(self.workers, total)) as pool:
            futures = {
                pool.submit(_run_point, self.params, point, self.tolerance): key
                for key, point in zip(missing, points, strict=True)
            }
            for done, fut in enumerate(as_completed(futures), start=1):
                self._results[futures[fut]] = fut.result()
                if progress is not None:
                    progress(done, total)

    def result(self, mu: float, sigma_mpa: float, patch_mm: float) -> StudyResult:
        """The study result of one condition, computed now if not yet known."""
        key = _key(mu, sigma_mpa, patch_mm)
        if key not in self._results:
            self.compute([key])
        return self._results[key]

    def results(self, keys: Sequence[StudyKey]) -> list[StudyResult]:
        """Study results of several conditions, in order (missing ones computed in one go)."""
        self.compute(keys)
        return [self._results[_key(*k)] for k in keys]


def _studies(params: ModelParams, studies: StudyCache | None) -> StudyCache:
    if studies is None:
        return StudyCache(params)
    if studies.params != params:
        raise InvalidParameterError("studies", "the study cache was computed with other model parameters")
    return studies


# -- homogeneous pad ---------------------------------------------------------------------


def homogeneous_analysis(params: ModelParams, mu: float = REFERENCE_MU) -> Analysis:
    """Equilibrium and modes of the homogeneous pad at ``mu`` (figure 2, the frequency targets)."""
    return analyse(params, mu=mu)


def homogeneous_sweep(params: ModelParams) -> Sweep:
    """Homogeneous friction sweep ``mu = 0.1, 0.11, ..., 1`` with its lock-in windows (figure 3)."""
    return sweep(params, mu_grid(*_SWEEP_MU))


def _within(value: float, reference: float, rel: float) -> bool:
    return abs(value - reference) <= rel * abs(reference)


def _pct(value: float, reference: float) -> str:
    return f"{100 * (value - reference) / reference:+.2f} %"


def homogeneous_frequency_targets(params: ModelParams, *, analysis: Analysis | None = None) -> list[TargetResult]:
    """Frequencies of the homogeneous pad at ``mu = 0.3``: stable pad translation, unstable coalesced pair."""
    a = analysis if analysis is not None else homogeneous_analysis(params)
    translation = max(a.modes, key=lambda m: m.participation["pad_translation"])
    others = [m for m in a.modes if m is not translation]
    pair_f = 0.5 * (others[0].frequency_hz + others[1].frequency_hz)
    coalesced = math.isclose(others[0].frequency_hz, others[1].frequency_hz, rel_tol=1e-9) and any(
        m.unstable for m in others
    )
    state = "coalesced, unstable" if coalesced else "not coalesced"
    return [
        TargetResult(
            name="homogeneous, mu = 0.3: pad translation mode",
            paper="7714 Hz, stable",
            ours=f"{translation.frequency_hz:.1f} Hz ({_pct(translation.frequency_hz, 7714)}), "
            + ("unstable" if translation.unstable else "stable"),
            acceptance="within ±2 % of 7714 Hz and stable",
            passed=_within(translation.frequency_hz, 7714, 0.02) and not translation.unstable,
        ),
        TargetResult(
            name="homogeneous, mu = 0.3: disc + pad tilt pair",
            paper="4326 Hz, coalesced and unstable",
            ours=f"{pair_f:.1f} Hz ({_pct(pair_f, 4326)}), {state}",
            acceptance="within ±2 % of 4326 Hz; the two modes share one frequency and one grows",
            passed=_within(pair_f, 4326, 0.02) and coalesced,
        ),
    ]


def homogeneous_stability_targets(params: ModelParams, *, sweep_result: Sweep | None = None) -> list[TargetResult]:
    """Stability of the homogeneous pad at ``mu = 0.2`` and ``0.6`` and the lock-in window around 0.3."""
    s = sweep_result if sweep_result is not None else homogeneous_sweep(params)
    out = []
    for mu in (0.2, 0.6):
        pts = [p for p in s.points if math.isclose(p.mu, mu, abs_tol=1e-9)]
        point = pts[0] if pts else analyse(params, mu=mu)
        out.append(
            TargetResult(
                name=f"homogeneous, mu = {mu:g}: stability",
                paper="stable",
                ours="unstable" if point.unstable else "stable",
                acceptance="no unstable mode",
                passed=not point.unstable,
            )
        )
    windows = [w for w in s.lock_in if w.mu_start <= REFERENCE_MU <= w.mu_end]
    if windows:
        w = windows[0]
        ours = f"lock-in for {w.mu_start:.4f} <= mu <= {w.mu_end:.4f} ({' + '.join(w.modes)})"
        passed = set(w.modes) == {"disc", "pad_tilt"}
    else:
        found = ", ".join(f"[{w.mu_start:.4f}, {w.mu_end:.4f}]" for w in s.lock_in) or "none"
        ours = f"no lock-in window contains 0.3 (windows: {found})"
        passed = False
    out.append(
        TargetResult(
            name="homogeneous: lock-in window",
            paper="disc mode and pad tilt coalesce between mu = 0.3 and 0.4; unstable at 0.3",
            ours=ours,
            acceptance="a lock-in window of the sweep 0.1..1 (edges bisected to 1e-4) contains mu = 0.3, "
            "and its modes are disc + pad tilt",
            passed=passed,
        )
    )
    return out


def tilt_trend_targets(params: ModelParams, *, sweep_result: Sweep | None = None) -> list[TargetResult]:
    """Trends over the homogeneous sweep: tilt frequency falls, the contact shortens, the disc barely moves.

    Outside the lock-in windows the tilt mode is the mode with the largest pad-tilt share of
    kinetic energy and the disc mode the one with the largest disc share.

    Notes
    -----
    The spec's "pad tilt frequency falls as mu grows (the contact shortens from the trailing
    edge)" is judged as its parenthesis explains it: the tilt frequency falls wherever the
    contact shortens, and overall over the sweep. While the contact covers the whole pad the
    friction terms alone move it (slightly upwards for the calibrated ``c < 0``); that part is
    reported, not judged. "The disc frequency barely moves" is judged where the disc mode is
    a mode of its own (disc share of kinetic energy >= 0.8): where it veers with another mode
    the two exchange identity and neither is "the disc frequency".
    """
    s = sweep_result if sweep_result is not None else homogeneous_sweep(params)
    free = [p for p in s.points if not p.unstable]
    mus = np.array([p.mu for p in free])
    tilt = np.array([max(p.modes, key=lambda m: m.participation["pad_tilt"]).frequency_hz for p in free])
    disc_modes = [max(p.modes, key=lambda m: m.participation["disc"]) for p in free]
    disc = np.array([m.frequency_hz for m in disc_modes])
    disc_share = np.array([m.participation["disc"] for m in disc_modes])
    free_stop = np.array([p.equilibrium.active_stop for p in free])
    shortening = np.diff(free_stop) < 0
    rises = np.diff(tilt) > 1e-9 * tilt[:-1]
    bad = np.flatnonzero(rises & shortening)
    full = free_stop == params.nx
    full_text = ""
    if full.sum() > 1:
        f_full = tilt[full]
        full_text = (
            f"; while the contact is complete (mu <= {mus[full].max():g}) it moves "
            f"{100 * (f_full[-1] / f_full[0] - 1):+.1f} % ({f_full[0]:.0f} -> {f_full[-1]:.0f} Hz)"
        )
    tilt_text = (
        f"{tilt[0]:.0f} Hz at mu = {mus[0]:g} to {tilt[-1]:.0f} Hz at mu = {mus[-1]:g}; "
        + (
            f"rises on {bad.size} of {int(shortening.sum())} steps where the contact shortens"
            if bad.size
            else f"falls on all {int(shortening.sum())} steps where the contact shortens"
        )
        + full_text
    )
    start = np.array([p.equilibrium.active_start for p in s.points])
    stop = np.array([p.equilibrium.active_stop for p in s.points])
    length = np.array([p.equilibrium.contact_length_m for p in s.points])
    shortens = bool(np.all(start == 0) and np.all(np.diff(stop) <= 0) and stop[-1] < stop[0])
    own = disc_share >= 0.8
    d = disc[own]
    dev = max(d.max() / d.mean() - 1, 1 - d.min() / d.mean())
    veer = disc[~own]
    veer_text = (
        f"; veering with another mode at {(~own).sum()} points (mu {mus[~own].min():g}-{mus[~own].max():g}, "
        f"{veer.min():.0f}-{veer.max():.0f} Hz)"
        if veer.size
        else ""
    )
    return [
        TargetResult(
            name="homogeneous: pad tilt frequency vs mu",
            paper="falls as mu grows (mu = 0.1 .. 1), as the contact shortens from the trailing edge",
            ours=tilt_text,
            acceptance="tilt-mode frequency lower at mu = 1 than at 0.1, and falling at every sweep step "
            "(0.01, outside lock-in) where the contact shortens",
            passed=bad.size == 0 and bool(shortening.any()) and tilt[-1] < tilt[0],
        ),
        TargetResult(
            name="homogeneous: contact length vs mu",
            paper="the contact shortens from the trailing edge as mu grows",
            ours=f"{length[0] * 1e3:.1f} mm at mu = {s.points[0].mu:g} to {length[-1] * 1e3:.1f} mm at "
            f"mu = {s.points[-1].mu:g}, " + ("always from column 0" if np.all(start == 0) else "leading edge opens"),
            acceptance="the contact always starts at the leading edge and its trailing end never moves back",
            passed=shortens,
        ),
        TargetResult(
            name="homogeneous: disc frequency vs mu",
            paper="barely moves",
            ours=f"{d.min():.0f}–{d.max():.0f} Hz where the disc mode is distinct (±{100 * dev:.1f} % of "
            f"its mean){veer_text}",
            acceptance="disc-mode frequency within ±5 % of its mean over the sweep, outside lock-in, where "
            "the disc mode holds >= 80 % of its kinetic energy in the disc",
            passed=dev <= 0.05,
        ),
    ]


def homogeneous_pressure_targets(params: ModelParams, *, analysis: Analysis | None = None) -> list[TargetResult]:
    """Pressure of the homogeneous pad at ``mu = 0.3``: maximum at the leading edge, about 1.2 MPa."""
    a = analysis if analysis is not None else homogeneous_analysis(params)
    p = a.equilibrium.pressure_pa
    column = int(np.argmax(p.max(axis=0)))
    pmax = float(p.max())
    leading = max(1, params.nx // 10)
    return [
        TargetResult(
            name="homogeneous, mu = 0.3: location of the pressure maximum",
            paper="at the leading edge",
            ours=f"column {column} of {params.nx} (column 0 is the leading edge)",
            acceptance="in the leading tenth of the pad",
            passed=column < leading,
        ),
        TargetResult(
            name="homogeneous, mu = 0.3: maximum pressure",
            paper="about 1.2 MPa",
            ours=f"{pmax / 1e6:.3f} MPa",
            acceptance="0.8–1.4 MPa",
            passed=0.8e6 <= pmax <= 1.4e6,
        ),
    ]


# -- Monte-Carlo -------------------------------------------------------------------------


def _fraction_text(r: StudyResult) -> str:
    lo, hi = r.ci95
    return f"{100 * r.unstable_fraction:.1f} % (95 % CI {100 * lo:.1f}–{100 * hi:.1f} %)"


def sigma_sweep_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Figure 5 (``mu = 0.3``, patch 1.5 mm): 100 % near 0, first stable cases, falling fraction, 1000 MPa."""
    cache = _studies(params, studies)
    keys = sigma_sweep_keys()
    res = cache.results(keys)
    sig = np.array([k[1] for k in keys])
    frac = np.array([r.unstable_fraction for r in res])
    upper = np.array([r.ci95[1] for r in res])
    n = cache.samples
    stable_at = np.flatnonzero(frac < 1.0)
    if stable_at.size:
        i = int(stable_at[0])
        before = f" (100 % at {sig[i - 1]:g} MPa)" if i > 0 else ""
        first_text = f"first stable cases at {sig[i]:g} MPa: {res[i].samples - res[i].unstable} of {n}{before}"
        first_ok = 30.0 <= sig[i] <= 200.0
    else:
        first_text = f"no stable case up to {sig[-1]:g} MPa"
        first_ok = False
    rises = np.flatnonzero(frac[1:] > upper[:-1])
    if rises.size:
        j = int(rises[0])
        fall_text = (
            f"rises significantly between {sig[j]:g} and {sig[j + 1]:g} MPa "
            f"({100 * frac[j]:.1f} -> {100 * frac[j + 1]:.1f} %)"
        )
    else:
        fall_text = f"{100 * frac[0]:.1f} % at {sig[0]:g} MPa to {100 * frac[-1]:.1f} % at {sig[-1]:g} MPa"
    last = res[-1]
    return [
        TargetResult(
            name="mu = 0.3, patch 1.5 mm, sigma near 0: unstable fraction",
            paper="100 %",
            ours=f"{_fraction_text(res[0])} at {sig[0]:g} MPa",
            acceptance=f"all {n} samples unstable at sigma = {sig[0]:g} MPa",
            passed=res[0].unstable == res[0].samples,
        ),
        TargetResult(
            name="mu = 0.3, patch 1.5 mm: first stable cases",
            paper="from about 60 MPa",
            ours=first_text,
            acceptance="the smallest sigma of the grid with a stable sample is 30–200 MPa",
            passed=first_ok,
        ),
        TargetResult(
            name="mu = 0.3, patch 1.5 mm: unstable fraction vs sigma",
            paper="falls as sigma grows",
            ours=fall_text,
            acceptance="no grid point above the 95 % upper bound of the previous one, and lower at 1000 MPa "
            "than at 1 MPa",
            passed=rises.size == 0 and frac[-1] < frac[0],
        ),
        TargetResult(
            name="mu = 0.3, patch 1.5 mm, sigma = 1000 MPa: unstable fraction",
            paper="30 %",
            ours=_fraction_text(last),
            acceptance="15–65 %",
            passed=0.15 <= last.unstable_fraction <= 0.65,
        ),
    ]


#: The paper's frequency ranges at sigma = 1000 MPa, patch 1.5 mm (Hz), by mode in frequency order.
_SIGMA1000_RANGES = (
    ("pad tilt", 0, 4035.0, 4387.0),
    ("disc", 1, 4286.0, 4387.0),
    ("pad translation", 2, 7568.0, 7830.0),
)


def sigma1000_frequency_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Frequency ranges over the samples at ``sigma = 1000 MPa``, patch 1.5 mm, ``mu = 0.3`` (figure 7).

    The modes of a study are sorted by frequency: the lowest is compared with the
    paper's tilt mode, the middle one with the disc mode, the highest with the pad
    translation mode.
    """
    cache = _studies(params, studies)
    r = cache.result(REFERENCE_MU, 1000.0, SIGMA_SWEEP_PATCH_MM)
    out = []
    for label, m, lo, hi in _SIGMA1000_RANGES:
        stats = r.modes[m]
        out.append(
            TargetResult(
                name=f"sigma = 1000 MPa, patch 1.5 mm: {label} frequency range (mode {m + 1} of 3)",
                paper=f"{lo:.0f}–{hi:.0f} Hz",
                ours=f"{stats.min:.0f}–{stats.max:.0f} Hz ({_pct(stats.min, lo)}, {_pct(stats.max, hi)})",
                acceptance="minimum and maximum each within ±3 % of the paper's",
                passed=_within(stats.min, lo, 0.03) and _within(stats.max, hi, 0.03),
            )
        )
    return out


#: Study conditions of the dispersion diagnostic: the paper's, and two with about half its
#: contact-stiffness spread (the total contact stiffness has a standard deviation ~ ``sigma * patch``).
DISPERSION_CONDITIONS_MPA_MM: tuple[tuple[float, float], ...] = ((1000.0, 1.5), (500.0, 1.5), (1000.0, 0.7))


@dataclass(frozen=True, slots=True, kw_only=True)
class DispersionRow:
    """Frequency ranges of one study condition against the paper's at ``sigma = 1000 MPa``, 1.5 mm.

    Attributes
    ----------
    sigma_mpa, patch_mm
        The study condition (``mu = 0.3``).
    ranges_hz
        ``(min, max)`` of each mode in frequency order (tilt, disc, pad translation).
    worst_end_pct
        The largest relative distance (%) of any range end from the paper's.
    translation_width_ratio
        Width of the pad-translation range over the paper's (7568–7830 Hz). The pad
        translation follows the total contact stiffness, so this ratio measures how
        much more the contact stiffness spreads here than in the paper.
    """

    sigma_mpa: float
    patch_mm: float
    ranges_hz: tuple[tuple[float, float], ...]
    worst_end_pct: float
    translation_width_ratio: float


def dispersion_diagnostic(params: ModelParams, *, studies: StudyCache | None = None) -> list[DispersionRow]:
    """The paper's sigma = 1000 MPa frequency ranges against ours at :data:`DISPERSION_CONDITIONS_MPA_MM`.

    Not a target: it shows how much of the range mismatch a smaller contact-stiffness
    spread would remove (``docs/calibration.md``).
    """
    cache = _studies(params, studies)
    rows = []
    for sigma, patch in DISPERSION_CONDITIONS_MPA_MM:
        r = cache.result(REFERENCE_MU, sigma, patch)
        ranges = tuple((r.modes[m].min, r.modes[m].max) for _, m, _, _ in _SIGMA1000_RANGES)
        worst = max(
            100.0 * abs(ours / paper - 1.0)
            for (lo, hi), (_, _, plo, phi) in zip(ranges, _SIGMA1000_RANGES, strict=True)
            for ours, paper in ((lo, plo), (hi, phi))
        )
        _, _, tlo, thi = _SIGMA1000_RANGES[2]
        rows.append(
            DispersionRow(
                sigma_mpa=sigma,
                patch_mm=patch,
                ranges_hz=ranges,
                worst_end_pct=worst,
                translation_width_ratio=(ranges[2][1] - ranges[2][0]) / (thi - tlo),
            )
        )
    return rows


def patch_size_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Figure 8 at ``sigma = 500 MPa``, ``mu = 0.3``: about 50 % at 5 mm, rising to 100 % for small patches."""
    cache = _studies(params, studies)
    big = cache.result(REFERENCE_MU, 500.0, 5.0)
    mid = cache.result(REFERENCE_MU, 500.0, 0.4)
    small_patches = [p for p in PATCH_GRID_MM if p <= 0.05 + 1e-12]
    small = cache.results([(REFERENCE_MU, 500.0, p) for p in small_patches])
    worst = min(small, key=lambda r: r.unstable_fraction)
    return [
        TargetResult(
            name="mu = 0.3, sigma = 500 MPa, patch 5 mm: unstable fraction",
            paper="about 50 %",
            ours=_fraction_text(big),
            acceptance="30–70 %",
            passed=0.30 <= big.unstable_fraction <= 0.70,
        ),
        TargetResult(
            name="mu = 0.3, sigma = 500 MPa, patch 0.4 mm: unstable fraction",
            paper="100 % from 0.4 mm down",
            ours=_fraction_text(mid),
            acceptance="at least 95 %",
            passed=mid.unstable_fraction >= 0.95,
        ),
        TargetResult(
            name="mu = 0.3, sigma = 500 MPa, patches <= 0.05 mm: unstable fraction",
            paper="100 %",
            ours=f"lowest {_fraction_text(worst)} over patches "
            + ", ".join(f"{p * 1e3:g}" for p in small_patches)
            + " µm",
            acceptance="100 % at every grid patch size <= 0.05 mm",
            passed=all(r.unstable == r.samples for r in small),
        ),
    ]


def mu06_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Figure 10 at ``mu = 0.6``: no unstable case for any sigma or patch size."""
    cache = _studies(params, studies)
    keys = patch_sweep_keys(0.6)
    res = cache.results(keys)
    total = sum(r.unstable for r in res)
    samples = sum(r.samples for r in res)
    worst_i = int(np.argmax([r.unstable for r in res]))
    where = f" (most at sigma = {keys[worst_i][1]:g} MPa, patch {keys[worst_i][2]:g} mm)" if total else ""
    return [
        TargetResult(
            name="mu = 0.6: unstable cases over all sigma and patch sizes",
            paper="none",
            ours=f"{total} of {samples} samples over {len(keys)} study points{where}",
            acceptance="zero",
            passed=total == 0,
        )
    ]


def pressure_map(
    params: ModelParams, sigma_mpa: float, patch_mm: float, seed: int, mu: float = REFERENCE_MU
) -> Analysis:
    """Analysis of one seeded random field, with its full ``(nz, nx)`` pressure map.

    The field is ``sample_cell_modulus(params, sigma, patch, default_rng(SeedSequence(seed)))``,
    the one ``squeal analyse --sigma-mpa S --patch-mm P --seed N`` uses.
    """
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    E = sample_cell_modulus(params, sigma_mpa * 1e6, patch_mm * 1e-3, rng)
    return analyse(params, mu=mu, modulus_pa=E)


def local_pressure_targets(
    params: ModelParams, *, seed: int = DEFAULT_SEED, maps: int = MAP_SAMPLES
) -> list[TargetResult]:
    """Local pressure at ``sigma = 1000 MPa``, patch 2 mm (figure 9): up to about 1.8 MPa.

    Uses the maximum pressure of ``maps`` seeded single-sample maps (seeds ``seed .. seed + maps - 1``).
    """
    peaks = np.array([pressure_map(params, 1000.0, 2.0, seed + i).equilibrium.max_pressure_pa for i in range(maps)])
    median = float(np.median(peaks))
    return [
        TargetResult(
            name="mu = 0.3, sigma = 1000 MPa, patch 2 mm: local pressure maximum",
            paper="up to about 1.8 MPa",
            ours=f"median {median / 1e6:.2f} MPa (range {peaks.min() / 1e6:.2f}–{peaks.max() / 1e6:.2f} MPa) "
            f"over {maps} maps, seeds {seed}–{seed + maps - 1}",
            acceptance="median over the maps of each map's maximum pressure within 1.4–2.2 MPa",
            passed=1.4e6 <= median <= 2.2e6,
        )
    ]


def small_patch_pressure_targets(
    params: ModelParams, *, seed: int = DEFAULT_SEED, maps: int = 5, patches_mm: Sequence[float] = (2.0, 0.2, 0.005)
) -> list[TargetResult]:
    """At ``sigma = 500 MPa`` the smaller the patches, the closer the pressure to the homogeneous one.

    The distance is the RMS difference between a sample's line load along ``x`` (the pressure
    averaged across the width ``z``, which is what the statics and the modes see) and the
    homogeneous one, relative to the homogeneous RMS; median over ``maps`` seeded samples. The
    cell-by-cell distance is reported too: it cannot fall while patches cover whole cells,
    because each cell then carries one patch's full modulus scatter.
    """
    p_hom = homogeneous_analysis(params).equilibrium.pressure_pa
    line_hom = p_hom.mean(axis=0)
    line_norm = float(np.sqrt(np.mean(line_hom**2)))
    cell_norm = float(np.sqrt(np.mean(p_hom**2)))
    line_dist, cell_dist = [], []
    for patch in patches_mm:
        line, cell = [], []
        for i in range(maps):
            p = pressure_map(params, 500.0, patch, seed + i).equilibrium.pressure_pa
            line.append(np.sqrt(np.mean((p.mean(axis=0) - line_hom) ** 2)))
            cell.append(np.sqrt(np.mean((p - p_hom) ** 2)))
        line_dist.append(float(np.median(line)) / line_norm)
        cell_dist.append(float(np.median(cell)) / cell_norm)

    def listing(d: list[float]) -> str:
        return ", ".join(f"{100 * v:.2f} % at {p:g} mm" for p, v in zip(patches_mm, d, strict=True))

    return [
        TargetResult(
            name="mu = 0.3, sigma = 500 MPa: pressure vs patch size",
            paper="the smaller the patches, the closer the pressure to the homogeneous one",
            ours=f"line-load distance {listing(line_dist)} (cell-by-cell: {listing(cell_dist)})",
            acceptance="relative RMS distance of the line load along x from the homogeneous one falls strictly "
            f"from each patch size to the next smaller (median over {maps} maps)",
            passed=bool(np.all(np.diff(line_dist) < 0)),
        )
    ]


def all_targets(
    params: ModelParams,
    *,
    studies: StudyCache | None = None,
    analysis: Analysis | None = None,
    sweep_result: Sweep | None = None,
    seed: int | None = None,
) -> list[TargetResult]:
    """Every target of spec section 8, in the order of the spec.

    Parameters
    ----------
    params
        Model parameters.
    studies
        Study results to reuse (computed at 1000 samples when ``None``).
    analysis
        Homogeneous analysis at ``mu = 0.3`` to reuse.
    sweep_result
        Homogeneous sweep of :func:`homogeneous_sweep` to reuse.
    seed
        First seed of the pressure maps (the study cache's seed by default).
    """
    cache = _studies(params, studies)
    a = analysis if analysis is not None else homogeneous_analysis(params)
    s = sweep_result if sweep_result is not None else homogeneous_sweep(params)
    map_seed = cache.seed if seed is None else seed
    return [
        *homogeneous_frequency_targets(params, analysis=a),
        *homogeneous_stability_targets(params, sweep_result=s),
        *tilt_trend_targets(params, sweep_result=s),
        *homogeneous_pressure_targets(params, analysis=a),
        *sigma_sweep_targets(params, studies=cache),
        *sigma1000_frequency_targets(params, studies=cache),
        *patch_size_targets(params, studies=cache),
        *small_patch_pressure_targets(params, seed=map_seed),
        *local_pressure_targets(params, seed=map_seed),
        *mu06_targets(params, studies=cache),
    ]
