"""Result objects of single analyses, sweeps and studies, with ``to_dict()`` for JSON edges."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "Analysis",
    "Equilibrium",
    "FrequencyStats",
    "LockInWindow",
    "Mode",
    "StudyResult",
    "Sweep",
]


@dataclass(frozen=True, slots=True)
class Equilibrium:
    """Static equilibrium of one sample (spec section 3).

    Attributes
    ----------
    q
        ``(3,)`` ``(y_d, y_p, phi)`` in m, m, rad.
    active_start, active_stop
        Columns ``active_start <= j < active_stop`` are in contact.
    normal_force_n
        Total contact force (N).
    contact_length_m
        Columns in contact that carry springs (chamfers and slots excluded, spec section 12) times ``dx`` (m).
    compression_m
        ``(nx,)`` spring compression ``delta_j`` (m), negative where open.
    pressure_pa
        ``(nz, nx)`` contact pressure ``E_ij delta_j / t`` (Pa), zero where open.
    stiffness
        ``(3, 3)`` stiffness matrix ``K(A, mu)``.
    """

    q: np.ndarray
    active_start: int
    active_stop: int
    normal_force_n: float
    contact_length_m: float
    compression_m: np.ndarray
    pressure_pa: np.ndarray
    stiffness: np.ndarray

    @property
    def max_pressure_pa(self) -> float:
        """Maximum contact pressure (Pa)."""
        return float(self.pressure_pa.max())


@dataclass(frozen=True, slots=True)
class Mode:
    """One complex mode (spec section 4)."""

    frequency_hz: float
    growth_rate_per_s: float
    damping_ratio: float
    unstable: bool
    participation: dict[str, float]

    @property
    def dominant_dof(self) -> str:
        """The DOF with the largest kinetic-energy share."""
        return max(self.participation, key=self.participation.__getitem__)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (the ``squeal analyse --json`` mode object)."""
        return {
            "frequency_hz": self.frequency_hz,
            "growth_rate_per_s": self.growth_rate_per_s,
            "damping_ratio": self.damping_ratio,
            "unstable": self.unstable,
            "participation": dict(self.participation),
        }


@dataclass(frozen=True, slots=True)
class Analysis:
    """Equilibrium and modes of one configuration."""

    mu: float
    equilibrium: Equilibrium
    modes: tuple[Mode, ...]

    @property
    def unstable(self) -> bool:
        """Whether any mode is unstable."""
        return any(m.unstable for m in self.modes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the ``squeal analyse --json`` contract."""
        return {
            "mu": self.mu,
            "unstable": self.unstable,
            "normal_force_n": self.equilibrium.normal_force_n,
            "contact_length_m": self.equilibrium.contact_length_m,
            "max_pressure_pa": self.equilibrium.max_pressure_pa,
            "modes": [m.to_dict() for m in self.modes],
        }


@dataclass(frozen=True, slots=True)
class LockInWindow:
    """A friction interval of mode lock-in.

    ``mu_start`` and ``mu_end`` are the critical friction coefficients (located by
    bisection); ``modes`` names the two modes that coalesce, by their dominant DOF
    just outside the window. ``open_start`` / ``open_end`` tell that the window
    reaches the edge of the swept range (not bisected there).
    """

    mu_start: float
    mu_end: float
    modes: tuple[str, ...]
    open_start: bool = False
    open_end: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping."""
        return {
            "mu_start": self.mu_start,
            "mu_end": self.mu_end,
            "modes": list(self.modes),
            "open_start": self.open_start,
            "open_end": self.open_end,
        }


@dataclass(frozen=True, slots=True)
class Sweep:
    """A friction sweep: one analysis per ``mu`` and the lock-in windows."""

    points: tuple[Analysis, ...]
    lock_in: tuple[LockInWindow, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the ``squeal sweep --json`` contract."""
        return {
            "points": [p.to_dict() for p in self.points],
            "lock_in": [w.to_dict() for w in self.lock_in],
        }


@dataclass(frozen=True, slots=True)
class FrequencyStats:
    """Frequency statistics of one mode over the samples (Hz)."""

    min: float
    max: float
    mean: float
    p05: float
    p50: float
    p95: float
    histogram: tuple[tuple[float, ...], tuple[int, ...]] | None = None

    @classmethod
    def of(cls, values: np.ndarray, bins: int | None = None) -> FrequencyStats:
        """Statistics of ``values`` (Hz); a histogram with ``bins`` bins on request."""
        p05, p50, p95 = np.percentile(values, [5, 50, 95])
        hist = None
        if bins:
            counts, edges = np.histogram(values, bins=bins)
            hist = (tuple(float(e) for e in edges), tuple(int(c) for c in counts))
        return cls(
            min=float(values.min()),
            max=float(values.max()),
            mean=float(values.mean()),
            p05=float(p05),
            p50=float(p50),
            p95=float(p95),
            histogram=hist,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping."""
        d: dict[str, Any] = {
            "min": self.min,
            "max": self.max,
            "mean": self.mean,
            "p05": self.p05,
            "p50": self.p50,
            "p95": self.p95,
        }
        if self.histogram is not None:
            d["histogram"] = {"edges": list(self.histogram[0]), "counts": list(self.histogram[1])}
        return d


@dataclass(frozen=True, slots=True)
class StudyResult:
    """Result of one Monte-Carlo study point (spec section 6).

    Attributes
    ----------
    samples
        Number of samples.
    unstable
        Number of unstable samples.
    ci95
        95 % Wilson interval of the unstable fraction.
    modes
        Frequency statistics per mode (sorted by frequency).
    unstable_mask, frequency_hz, growth_rate_per_s
        Per-sample data: ``(samples,)`` and ``(samples, 3)``; kept for plots, not serialised.
    """

    samples: int
    unstable: int
    ci95: tuple[float, float]
    modes: tuple[FrequencyStats, ...]
    unstable_mask: np.ndarray = field(repr=False, compare=False)
    frequency_hz: np.ndarray = field(repr=False, compare=False)
    growth_rate_per_s: np.ndarray = field(repr=False, compare=False)

    @property
    def unstable_fraction(self) -> float:
        """Fraction of unstable samples."""
        return self.unstable / self.samples

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the ``squeal study --json`` contract."""
        return {
            "samples": self.samples,
            "unstable": self.unstable,
            "unstable_fraction": self.unstable_fraction,
            "ci95": list(self.ci95),
            "modes": [{"frequency_hz": m.to_dict()} for m in self.modes],
        }
