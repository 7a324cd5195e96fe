"""The paper's validation targets (spec section 8): one declarative table and its evaluation.

:data:`TARGETS` lists every target of spec section 8 once, in the spec's order: what is
checked, the paper's statement and value, the acceptance band and its wording. The
``*_targets`` functions evaluate one group of them on computed results and return
:class:`TargetResult` objects (ours, pass/fail and the deviation from the paper's
value); :mod:`squeal_model.paper.calibration` fits parameters to the same bands. The
pad-translation mode is picked one way everywhere, by participation
(:func:`pad_translation_mode`).

The homogeneous groups take an optional precomputed
:class:`~squeal_model.results.Analysis` (``mu = 0.3``) or
:class:`~squeal_model.results.Sweep` (``mu = 0.1 .. 1``); the Monte-Carlo groups read
their study points from a :class:`~squeal_model.paper.campaign.StudyCache`, so that
:func:`squeal_model.paper.reproduce` evaluates the targets on the very study results
behind its figures. The module only computes: no files, no printing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..analysis import analyse
from ..params import ModelParams
from ..results import Analysis, FrequencyStats, Mode, StudyResult, Sweep
from .campaign import (
    DEFAULT_SEED,
    MAP_SAMPLES,
    PATCH_GRID_MM,
    REFERENCE_MU,
    SIGMA_SWEEP_PATCH_MM,
    StudyCache,
    homogeneous_analysis,
    homogeneous_sweep,
    patch_sweep_keys,
    pressure_map,
    sigma_sweep_keys,
    studies_for,
)

__all__ = [
    "DISPERSION_CONDITIONS_MPA_MM",
    "TARGET",
    "TARGETS",
    "DispersionRow",
    "Target",
    "TargetResult",
    "all_targets",
    "dispersion_diagnostic",
    "homogeneous_frequency_targets",
    "homogeneous_pressure_targets",
    "homogeneous_stability_targets",
    "local_pressure_targets",
    "mu06_targets",
    "pad_translation_mode",
    "patch_size_targets",
    "sigma1000_frequency_targets",
    "sigma_sweep_targets",
    "small_patch_pressure_targets",
    "tilt_trend_targets",
]


@dataclass(frozen=True, slots=True, kw_only=True)
class Target:
    """One target of spec section 8, as data.

    Attributes
    ----------
    key
        Stable identifier (``"pad_translation_hz"``...).
    name
        What is checked.
    paper
        The paper's statement.
    acceptance
        The rule that decides pass or fail, in words.
    paper_value
        The paper's number in :attr:`unit` (``None`` for a statement without one).
    low, high
        The acceptance band of the measured value (inclusive), when it is a number.
    paper_range
        For a frequency range: the paper's ``(low, high)`` ends (Hz), each accepted
        within :attr:`relative_tolerance`.
    relative_tolerance
        Relative acceptance of each end of :attr:`paper_range`.
    unit
        Unit of :attr:`paper_value`, :attr:`low` and :attr:`high` (``"fraction"`` for
        unstable fractions, shown in %).
    """

    key: str
    name: str
    paper: str
    acceptance: str
    paper_value: float | None = None
    low: float | None = None
    high: float | None = None
    paper_range: tuple[float, float] | None = None
    relative_tolerance: float | None = None
    unit: str = ""

    def accepts(self, value: float) -> bool:
        """Whether ``value`` lies in the band ``[low, high]`` (an open side is unbounded)."""
        lo = -math.inf if self.low is None else self.low
        hi = math.inf if self.high is None else self.high
        return bool(lo <= value <= hi)

    def deviation(self, value: float | tuple[float, float] | None) -> str:
        """Our value against the paper's, as a relative difference (``"+1.2 %"``), or ``"–"``."""
        if value is None:
            return "–"
        if isinstance(value, tuple):
            if self.paper_range is None:
                return "–"
            return ", ".join(_relative(v, p) for v, p in zip(value, self.paper_range, strict=True))
        if self.paper_value is None:
            return "–"
        if self.paper_value == 0:
            return f"{value:+g} {self.unit}".strip()
        if self.unit == "fraction":
            points = 100 * (value - self.paper_value)
            return f"{points:+.1f} points ({_relative(value, self.paper_value)})"
        return _relative(value, self.paper_value)


def _relative(value: float, reference: float) -> str:
    return f"{100 * (value - reference) / reference:+.2f} %"


_RANGE_TOLERANCE = 0.03


def _frequency_range(key: str, mode: str, number: int, paper_hz: tuple[float, float]) -> Target:
    """The target of a mode's frequency range over the samples at sigma = 1000 MPa, patch 1.5 mm."""
    return Target(
        key=key,
        name=f"sigma = 1000 MPa, patch 1.5 mm: {mode} frequency range (mode {number} of 3)",
        paper=f"{paper_hz[0]:.0f}–{paper_hz[1]:.0f} Hz",
        acceptance=f"p05 and p95 over the samples each within ±{100 * _RANGE_TOLERANCE:g} % of the paper's ends "
        "(min–max reported)",
        paper_range=paper_hz,
        relative_tolerance=_RANGE_TOLERANCE,
        unit="Hz",
    )


#: Every target of spec section 8, in the spec's order.
TARGETS: tuple[Target, ...] = (
    Target(
        key="pad_translation_hz",
        name="homogeneous, mu = 0.3: pad translation mode",
        paper="7714 Hz, stable",
        acceptance="within ±2 % of 7714 Hz and stable (the mode with the largest pad-translation participation)",
        unit="Hz",
        paper_value=7714.0,
        low=0.98 * 7714.0,
        high=1.02 * 7714.0,
    ),
    Target(
        key="coalesced_pair_hz",
        name="homogeneous, mu = 0.3: disc + pad tilt pair",
        paper="4326 Hz, coalesced and unstable",
        acceptance="within ±2 % of 4326 Hz; the two modes share one frequency and one grows",
        unit="Hz",
        paper_value=4326.0,
        low=0.98 * 4326.0,
        high=1.02 * 4326.0,
    ),
    Target(
        key="stable_mu_0.2",
        name="homogeneous, mu = 0.2: stability",
        paper="stable",
        acceptance="no unstable mode",
    ),
    Target(
        key="stable_mu_0.6",
        name="homogeneous, mu = 0.6: stability",
        paper="stable",
        acceptance="no unstable mode",
    ),
    Target(
        key="lock_in_window",
        name="homogeneous: lock-in window",
        paper="disc mode and pad tilt coalesce between mu = 0.3 and 0.4; unstable at 0.3",
        acceptance="a lock-in window of the sweep 0.1..1 (edges bisected to 1e-4) contains mu = 0.3 and lies "
        "inside (0.2, 0.6), and its branches are disc + pad tilt",
        paper_value=REFERENCE_MU,
        low=0.2,
        high=0.6,
    ),
    Target(
        key="tilt_trend",
        name="homogeneous: pad tilt frequency vs mu",
        paper="falls as mu grows (mu = 0.1 .. 1), as the contact shortens from the trailing edge",
        acceptance="tilt-mode frequency lower at mu = 1 than at 0.1, and falling at every sweep step "
        "(0.01, outside lock-in) where the contact shortens",
    ),
    Target(
        key="contact_length",
        name="homogeneous: contact length vs mu",
        paper="the contact shortens from the trailing edge as mu grows",
        acceptance="the contact always starts at the leading edge and its trailing end never moves back",
    ),
    Target(
        key="disc_frequency",
        name="homogeneous: disc frequency vs mu",
        paper="barely moves",
        acceptance="disc-mode frequency within ±5 % of its mean over the sweep, outside lock-in, where "
        "the disc mode holds >= 80 % of its kinetic energy in the disc",
        high=0.05,
        unit="fraction",
    ),
    Target(
        key="pressure_location",
        name="homogeneous, mu = 0.3: location of the pressure maximum",
        paper="at the leading edge",
        acceptance="in the leading tenth of the pad",
    ),
    Target(
        key="max_pressure_mpa",
        name="homogeneous, mu = 0.3: maximum pressure",
        paper="about 1.2 MPa",
        acceptance="0.8–1.4 MPa",
        paper_value=1.2,
        low=0.8,
        high=1.4,
        unit="MPa",
    ),
    Target(
        key="fraction_sigma_near_0",
        name="mu = 0.3, patch 1.5 mm, sigma near 0: unstable fraction",
        paper="100 %",
        acceptance="every sample unstable at the smallest sigma of the grid",
        paper_value=1.0,
        low=1.0,
        high=1.0,
        unit="fraction",
    ),
    Target(
        key="first_stable_sigma_mpa",
        name="mu = 0.3, patch 1.5 mm: first stable cases",
        paper="from about 60 MPa",
        acceptance="the smallest sigma of the grid with a stable sample is 30–200 MPa",
        paper_value=60.0,
        low=30.0,
        high=200.0,
        unit="MPa",
    ),
    Target(
        key="fraction_falls",
        name="mu = 0.3, patch 1.5 mm: unstable fraction vs sigma",
        paper="falls as sigma grows",
        acceptance="no grid point above the 95 % upper bound of the previous one, and lower at 1000 MPa than at 1 MPa",
    ),
    Target(
        key="fraction_sigma_1000",
        name="mu = 0.3, patch 1.5 mm, sigma = 1000 MPa: unstable fraction",
        paper="30 %",
        acceptance="15–65 %",
        paper_value=0.30,
        low=0.15,
        high=0.65,
        unit="fraction",
    ),
    _frequency_range("range_tilt_hz", "pad tilt", 1, (4035.0, 4387.0)),
    _frequency_range("range_disc_hz", "disc", 2, (4286.0, 4387.0)),
    _frequency_range("range_translation_hz", "pad translation", 3, (7568.0, 7830.0)),
    Target(
        key="fraction_500_5mm",
        name="mu = 0.3, sigma = 500 MPa, patch 5 mm: unstable fraction",
        paper="about 50 %",
        acceptance="30–70 %",
        paper_value=0.5,
        low=0.30,
        high=0.70,
        unit="fraction",
    ),
    Target(
        key="fraction_500_0.4mm",
        name="mu = 0.3, sigma = 500 MPa, patch 0.4 mm: unstable fraction",
        paper="100 % from 0.4 mm down",
        acceptance="at least 95 %",
        paper_value=1.0,
        low=0.95,
        high=1.0,
        unit="fraction",
    ),
    Target(
        key="fraction_500_small",
        name="mu = 0.3, sigma = 500 MPa, patches <= 0.05 mm: unstable fraction",
        paper="100 %",
        acceptance="100 % at every grid patch size <= 0.05 mm",
        paper_value=1.0,
        low=1.0,
        high=1.0,
        unit="fraction",
    ),
    Target(
        key="pressure_vs_patch",
        name="mu = 0.3, sigma = 500 MPa: pressure vs patch size",
        paper="the smaller the patches, the closer the pressure to the homogeneous one",
        acceptance="relative RMS distance of the line load along x from the homogeneous one falls strictly "
        "from each patch size to the next smaller (median over the maps)",
    ),
    Target(
        key="local_pressure_mpa",
        name="mu = 0.3, sigma = 1000 MPa, patch 2 mm: local pressure maximum",
        paper="up to about 1.8 MPa",
        acceptance="median over the maps of each map's maximum pressure within 1.4–2.2 MPa",
        paper_value=1.8,
        low=1.4,
        high=2.2,
        unit="MPa",
    ),
    Target(
        key="mu06_unstable",
        name="mu = 0.6: unstable cases over all sigma and patch sizes",
        paper="none",
        acceptance="zero",
        paper_value=0.0,
        low=0.0,
        high=0.0,
        unit="samples",
    ),
)

#: :data:`TARGETS` by key.
TARGET: dict[str, Target] = {t.key: t for t in TARGETS}


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetResult:
    """One evaluated target of spec section 8.

    Attributes
    ----------
    key
        The :class:`Target`'s key.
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
    deviation
        Our value against the paper's (relative difference, ``"–"`` without a paper value).
    """

    key: str
    name: str
    paper: str
    ours: str
    acceptance: str
    passed: bool
    deviation: str = "–"

    def to_dict(self) -> dict[str, object]:
        """JSON-ready mapping."""
        return {
            "key": self.key,
            "name": self.name,
            "paper": self.paper,
            "ours": self.ours,
            "acceptance": self.acceptance,
            "passed": self.passed,
            "deviation": self.deviation,
        }


def _result(key: str, *, ours: str, passed: bool, value: float | tuple[float, float] | None = None) -> TargetResult:
    t = TARGET[key]
    return TargetResult(
        key=key,
        name=t.name,
        paper=t.paper,
        ours=ours,
        acceptance=t.acceptance,
        passed=bool(passed),
        deviation=t.deviation(value),
    )


def pad_translation_mode(analysis: Analysis) -> Mode:
    """The pad-translation mode of an analysis: the one with the largest pad-translation participation."""
    return max(analysis.modes, key=lambda m: m.participation["pad_translation"])


def homogeneous_frequency_targets(params: ModelParams, *, analysis: Analysis | None = None) -> list[TargetResult]:
    """Frequencies of the homogeneous pad at ``mu = 0.3``: stable pad translation, unstable coalesced pair."""
    a = analysis if analysis is not None else homogeneous_analysis(params)
    translation = pad_translation_mode(a)
    others = [m for m in a.modes if m is not translation]
    pair_f = 0.5 * (others[0].frequency_hz + others[1].frequency_hz)
    coalesced = math.isclose(others[0].frequency_hz, others[1].frequency_hz, rel_tol=1e-9) and any(
        m.unstable for m in others
    )
    state = "coalesced, unstable" if coalesced else "not coalesced"
    return [
        _result(
            "pad_translation_hz",
            ours=f"{translation.frequency_hz:.1f} Hz, " + ("unstable" if translation.unstable else "stable"),
            passed=TARGET["pad_translation_hz"].accepts(translation.frequency_hz) and not translation.unstable,
            value=translation.frequency_hz,
        ),
        _result(
            "coalesced_pair_hz",
            ours=f"{pair_f:.1f} Hz, {state}",
            passed=TARGET["coalesced_pair_hz"].accepts(pair_f) and coalesced,
            value=pair_f,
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
            _result(f"stable_mu_{mu:g}", ours="unstable" if point.unstable else "stable", passed=not point.unstable)
        )
    band = TARGET["lock_in_window"]
    windows = [w for w in s.lock_in if w.mu_start <= REFERENCE_MU <= w.mu_end]
    if windows:
        w = windows[0]
        ours = f"lock-in for {w.mu_start:.4f} <= mu <= {w.mu_end:.4f} ({' + '.join(w.modes)})"
        assert band.low is not None and band.high is not None
        inside = band.low < w.mu_start and w.mu_end < band.high
        passed = set(w.modes) == {"disc", "pad_tilt"} and inside
    else:
        found = ", ".join(f"[{w.mu_start:.4f}, {w.mu_end:.4f}]" for w in s.lock_in) or "none"
        ours = f"no lock-in window contains 0.3 (windows: {found})"
        passed = False
    out.append(_result("lock_in_window", ours=ours, passed=passed))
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
    free_stop = np.array([p.active_stop for p in free])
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
    start, stop, length = s.active_start, s.active_stop, s.contact_length_m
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
        _result(
            "tilt_trend",
            ours=tilt_text,
            passed=bad.size == 0 and bool(shortening.any()) and tilt[-1] < tilt[0],
        ),
        _result(
            "contact_length",
            ours=f"{length[0] * 1e3:.1f} mm at mu = {s.points[0].mu:g} to {length[-1] * 1e3:.1f} mm at "
            f"mu = {s.points[-1].mu:g}, " + ("always from column 0" if np.all(start == 0) else "leading edge opens"),
            passed=shortens,
        ),
        _result(
            "disc_frequency",
            ours=f"{d.min():.0f}–{d.max():.0f} Hz where the disc mode is distinct (±{100 * dev:.1f} % of "
            f"its mean){veer_text}",
            passed=TARGET["disc_frequency"].accepts(dev),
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
        _result(
            "pressure_location",
            ours=f"column {column} of {params.nx} (column 0 is the leading edge)",
            passed=column < leading,
        ),
        _result(
            "max_pressure_mpa",
            ours=f"{pmax / 1e6:.3f} MPa",
            passed=TARGET["max_pressure_mpa"].accepts(pmax / 1e6),
            value=pmax / 1e6,
        ),
    ]


# -- Monte-Carlo -------------------------------------------------------------------------


def _fraction_text(r: StudyResult) -> str:
    lo, hi = r.ci95
    return f"{100 * r.unstable_fraction:.1f} % (95 % CI {100 * lo:.1f}–{100 * hi:.1f} %)"


def sigma_sweep_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Figure 5 (``mu = 0.3``, patch 1.5 mm): 100 % near 0, first stable cases, falling fraction, 1000 MPa."""
    cache = studies_for(params, studies)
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
        first_ok = TARGET["first_stable_sigma_mpa"].accepts(float(sig[i]))
        first: float | None = float(sig[i])
    else:
        first_text = f"no stable case up to {sig[-1]:g} MPa"
        first_ok = False
        first = None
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
        _result(
            "fraction_sigma_near_0",
            ours=f"{_fraction_text(res[0])} at {sig[0]:g} MPa ({n} samples)",
            passed=res[0].unstable == res[0].samples,
            value=res[0].unstable_fraction,
        ),
        _result("first_stable_sigma_mpa", ours=first_text, passed=first_ok, value=first),
        _result("fraction_falls", ours=fall_text, passed=rises.size == 0 and frac[-1] < frac[0]),
        _result(
            "fraction_sigma_1000",
            ours=_fraction_text(last),
            passed=TARGET["fraction_sigma_1000"].accepts(last.unstable_fraction),
            value=last.unstable_fraction,
        ),
    ]


#: Keys of the frequency-range targets at sigma = 1000 MPa, by mode in frequency order (tilt, disc, translation).
_RANGE_KEYS = ("range_tilt_hz", "range_disc_hz", "range_translation_hz")


def _range_passes(key: str, stats: FrequencyStats) -> bool:
    t = TARGET[key]
    assert t.paper_range is not None and t.relative_tolerance is not None
    return all(
        abs(ours - paper) <= t.relative_tolerance * paper
        for ours, paper in zip((stats.p05, stats.p95), t.paper_range, strict=True)
    )


def sigma1000_frequency_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Frequency ranges over the samples at ``sigma = 1000 MPa``, patch 1.5 mm, ``mu = 0.3`` (figure 7).

    The modes of a study are sorted by frequency: the lowest is compared with the
    paper's tilt mode, the middle one with the disc mode, the highest with the pad
    translation mode. Judged on the central 90 % of the samples (p05–p95, spec
    section 8 as amended); min–max are reported beside.
    """
    cache = studies_for(params, studies)
    r = cache.result(REFERENCE_MU, 1000.0, SIGMA_SWEEP_PATCH_MM)
    out = []
    for m, key in enumerate(_RANGE_KEYS):
        stats = r.modes[m]
        out.append(
            _result(
                key,
                ours=f"p05–p95 {stats.p05:.0f}–{stats.p95:.0f} Hz (min–max {stats.min:.0f}–{stats.max:.0f} Hz)",
                passed=_range_passes(key, stats),
                value=(stats.p05, stats.p95),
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
    cache = studies_for(params, studies)
    rows = []
    for sigma, patch in DISPERSION_CONDITIONS_MPA_MM:
        r = cache.result(REFERENCE_MU, sigma, patch)
        ranges = tuple((r.modes[m].min, r.modes[m].max) for m in range(len(_RANGE_KEYS)))
        paper_ranges = [TARGET[k].paper_range for k in _RANGE_KEYS]
        worst = max(
            100.0 * abs(ours / paper - 1.0)
            for (lo, hi), pr in zip(ranges, paper_ranges, strict=True)
            if pr is not None
            for ours, paper in ((lo, pr[0]), (hi, pr[1]))
        )
        translation = paper_ranges[2]
        assert translation is not None
        tlo, thi = translation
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
    cache = studies_for(params, studies)
    big = cache.result(REFERENCE_MU, 500.0, 5.0)
    mid = cache.result(REFERENCE_MU, 500.0, 0.4)
    small_patches = [p for p in PATCH_GRID_MM if p <= 0.05 + 1e-12]
    small = cache.results([(REFERENCE_MU, 500.0, p) for p in small_patches])
    worst = min(small, key=lambda r: r.unstable_fraction)
    return [
        _result(
            "fraction_500_5mm",
            ours=_fraction_text(big),
            passed=TARGET["fraction_500_5mm"].accepts(big.unstable_fraction),
            value=big.unstable_fraction,
        ),
        _result(
            "fraction_500_0.4mm",
            ours=_fraction_text(mid),
            passed=TARGET["fraction_500_0.4mm"].accepts(mid.unstable_fraction),
            value=mid.unstable_fraction,
        ),
        _result(
            "fraction_500_small",
            ours=f"lowest {_fraction_text(worst)} over patches "
            + ", ".join(f"{p * 1e3:g}" for p in small_patches)
            + " µm",
            passed=all(r.unstable == r.samples for r in small),
            value=worst.unstable_fraction,
        ),
    ]


def mu06_targets(params: ModelParams, *, studies: StudyCache | None = None) -> list[TargetResult]:
    """Figure 10 at ``mu = 0.6``: no unstable case for any sigma or patch size."""
    cache = studies_for(params, studies)
    keys = patch_sweep_keys(0.6)
    res = cache.results(keys)
    total = sum(r.unstable for r in res)
    samples = sum(r.samples for r in res)
    worst_i = int(np.argmax([r.unstable for r in res]))
    where = f" (most at sigma = {keys[worst_i][1]:g} MPa, patch {keys[worst_i][2]:g} mm)" if total else ""
    return [
        _result(
            "mu06_unstable",
            ours=f"{total} of {samples} samples over {len(keys)} study points{where}",
            passed=TARGET["mu06_unstable"].accepts(total),
            value=float(total),
        )
    ]


def local_pressure_targets(
    params: ModelParams, *, seed: int = DEFAULT_SEED, maps: int = MAP_SAMPLES
) -> list[TargetResult]:
    """Local pressure at ``sigma = 1000 MPa``, patch 2 mm (figure 9): up to about 1.8 MPa.

    Uses the maximum pressure of ``maps`` seeded single-sample maps (seeds ``seed .. seed + maps - 1``).
    """
    peaks = np.array([pressure_map(params, 1000.0, 2.0, seed + i).equilibrium.max_pressure_pa for i in range(maps)])
    median = float(np.median(peaks))
    return [
        _result(
            "local_pressure_mpa",
            ours=f"median {median / 1e6:.2f} MPa (range {peaks.min() / 1e6:.2f}–{peaks.max() / 1e6:.2f} MPa) "
            f"over {maps} maps, seeds {seed}–{seed + maps - 1}",
            passed=TARGET["local_pressure_mpa"].accepts(median / 1e6),
            value=median / 1e6,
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
        _result(
            "pressure_vs_patch",
            ours=f"line-load distance {listing(line_dist)} (cell-by-cell: {listing(cell_dist)}; median over "
            f"{maps} maps)",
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
    cache = studies_for(params, studies)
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
