"""Result objects of single analyses, sweeps and studies, with ``to_dict()`` for JSON edges."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np

from .modes import DOF_NAMES

__all__ = [
    "TRANSIENT_PERCENTILES",
    "Analysis",
    "Equilibrium",
    "FrequencyStats",
    "LockInWindow",
    "Mode",
    "StudyResult",
    "Sweep",
    "SweepPoint",
    "TransientStudyResult",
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

    ``mu_start`` and ``mu_end`` are the first and the last unstable friction
    coefficients on the lattice of multiples of the sweep's ``precision`` (located by
    bisection on that lattice, so they do not depend on the sweep's step); ``modes``
    names the two tracked branches that coalesce (spec section 14). ``open_start`` /
    ``open_end`` tell that the window reaches the edge of the swept range (not
    bisected there).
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
class SweepPoint:
    """What a sweep keeps of one friction coefficient (no pressure map: see :func:`squeal_model.analyse`).

    ``modes`` are sorted by frequency; ``branches[k]`` is the name of the tracked branch
    (spec section 14) that mode ``k`` belongs to here.
    """

    mu: float
    unstable: bool
    normal_force_n: float
    contact_length_m: float
    max_pressure_pa: float
    active_start: int
    active_stop: int
    modes: tuple[Mode, ...]
    branches: tuple[str, ...]

    def mode(self, branch: str) -> Mode:
        """The mode of branch ``branch`` (``"disc"``, ``"pad_translation"``, ``"pad_tilt"``) at this point."""
        return self.modes[self.branches.index(branch)]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the keys of :meth:`Analysis.to_dict`."""
        return {
            "mu": self.mu,
            "unstable": self.unstable,
            "normal_force_n": self.normal_force_n,
            "contact_length_m": self.contact_length_m,
            "max_pressure_pa": self.max_pressure_pa,
            "modes": [m.to_dict() for m in self.modes],
        }


class _SweepPoints(Sequence[SweepPoint]):
    """The points of a :class:`Sweep`, made on access from its arrays."""

    __slots__ = ("_sweep",)

    def __init__(self, sweep: Sweep) -> None:
        self._sweep = sweep

    def __len__(self) -> int:
        return int(self._sweep.mu.size)

    @overload
    def __getitem__(self, index: int) -> SweepPoint: ...
    @overload
    def __getitem__(self, index: slice) -> list[SweepPoint]: ...
    def __getitem__(self, index: int | slice) -> SweepPoint | list[SweepPoint]:
        if isinstance(index, slice):
            return [self._sweep.point(i) for i in range(*index.indices(len(self)))]
        return self._sweep.point(index)


@dataclass(frozen=True, slots=True, eq=False)
class Sweep:
    """A friction sweep: per-point arrays, the tracked branches and the lock-in windows.

    Attributes
    ----------
    mu
        ``(n,)`` friction coefficients.
    unstable
        ``(n,)`` whether any mode is unstable.
    normal_force_n, contact_length_m, max_pressure_pa
        ``(n,)`` equilibrium summaries (N, m, Pa).
    active_start, active_stop
        ``(n,)`` contact run ``active_start <= j < active_stop``.
    frequency_hz, growth_rate_per_s, damping_ratio, mode_unstable
        ``(n, 3)`` modes sorted by frequency.
    participation
        ``(n, 3, 3)`` kinetic-energy share ``[point, mode, dof]``.
    branch_names
        Names of the three branches (spec section 14), each given once at the first point.
    branch_mode
        ``(n, 3)`` index of the sorted mode that branch ``b`` is at each point.
    lock_in
        The lock-in windows.
    """

    mu: np.ndarray
    unstable: np.ndarray
    normal_force_n: np.ndarray
    contact_length_m: np.ndarray
    max_pressure_pa: np.ndarray
    active_start: np.ndarray
    active_stop: np.ndarray
    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray
    damping_ratio: np.ndarray
    mode_unstable: np.ndarray
    participation: np.ndarray
    branch_names: tuple[str, ...]
    branch_mode: np.ndarray
    lock_in: tuple[LockInWindow, ...]

    @property
    def points(self) -> Sequence[SweepPoint]:
        """The points, in order (made on access)."""
        return _SweepPoints(self)

    def __len__(self) -> int:
        return int(self.mu.size)

    def point(self, i: int) -> SweepPoint:
        """Point ``i`` of the sweep."""
        i = range(self.mu.size)[i]
        modes = tuple(
            Mode(
                frequency_hz=float(self.frequency_hz[i, k]),
                growth_rate_per_s=float(self.growth_rate_per_s[i, k]),
                damping_ratio=float(self.damping_ratio[i, k]),
                unstable=bool(self.mode_unstable[i, k]),
                participation={name: float(self.participation[i, k, d]) for d, name in enumerate(DOF_NAMES)},
            )
            for k in range(3)
        )
        names = [""] * 3
        for b, name in enumerate(self.branch_names):
            names[int(self.branch_mode[i, b])] = name
        return SweepPoint(
            mu=float(self.mu[i]),
            unstable=bool(self.unstable[i]),
            normal_force_n=float(self.normal_force_n[i]),
            contact_length_m=float(self.contact_length_m[i]),
            max_pressure_pa=float(self.max_pressure_pa[i]),
            active_start=int(self.active_start[i]),
            active_stop=int(self.active_stop[i]),
            modes=modes,
            branches=tuple(names),
        )

    def branch(self, name: str, values: np.ndarray) -> np.ndarray:
        """``(n,)`` the ``(n, 3)`` per-mode ``values`` (e.g. :attr:`frequency_hz`) along branch ``name``."""
        b = self.branch_names.index(name)
        picked: np.ndarray = np.take_along_axis(values, self.branch_mode[:, b : b + 1], axis=1)[:, 0]
        return picked

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the ``squeal sweep --json`` contract.

        ``branches`` lists each tracked branch with the index of its mode (in the
        point's frequency order) at every point.
        """
        return {
            "points": [p.to_dict() for p in self.points],
            "branches": [
                {"name": name, "mode_index": [int(v) for v in self.branch_mode[:, b]]}
                for b, name in enumerate(self.branch_names)
            ],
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
        return cls._of(values, np.percentile(values, [5, 50, 95]), bins)

    @classmethod
    def of_modes(cls, values: np.ndarray, bins: int | None = None) -> tuple[FrequencyStats, ...]:
        """Statistics of each column of ``values`` ``(samples, modes)``: :meth:`of` of each, percentiles in one pass."""
        percentiles = np.percentile(values, [5, 50, 95], axis=0)
        return tuple(cls._of(values[:, m], percentiles[:, m], bins) for m in range(values.shape[1]))

    @classmethod
    def _of(cls, values: np.ndarray, percentiles: np.ndarray, bins: int | None) -> FrequencyStats:
        p05, p50, p95 = percentiles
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
    field_tolerance, covariance_error_bound
        A correlated point drawn with a ``field_tolerance`` (spec section 11 amendment): the
        tolerance and the sampler's bound on the error of any covariance entry; ``None`` when exact.
    """

    samples: int
    unstable: int
    ci95: tuple[float, float]
    modes: tuple[FrequencyStats, ...]
    unstable_mask: np.ndarray = field(repr=False, compare=False)
    frequency_hz: np.ndarray = field(repr=False, compare=False)
    growth_rate_per_s: np.ndarray = field(repr=False, compare=False)
    field_tolerance: float | None = None
    covariance_error_bound: float | None = None

    @property
    def unstable_fraction(self) -> float:
        """Fraction of unstable samples."""
        return self.unstable / self.samples

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping, the ``squeal study --json`` contract.

        ``field_tolerance`` and ``covariance_error_bound`` appear when the point used a tolerance.
        """
        d: dict[str, Any] = {
            "samples": self.samples,
            "unstable": self.unstable,
            "unstable_fraction": self.unstable_fraction,
            "ci95": list(self.ci95),
            "modes": [{"frequency_hz": m.to_dict()} for m in self.modes],
        }
        if self.field_tolerance is not None:
            d["field_tolerance"] = self.field_tolerance
            d["covariance_error_bound"] = self.covariance_error_bound
        return d


#: Percentiles of the saturated peak velocity a transient study reports.
TRANSIENT_PERCENTILES = (5, 25, 50, 75, 95)


def _percentiles(values: np.ndarray) -> dict[str, float] | None:
    if values.size == 0:
        return None
    q = np.percentile(values, TRANSIENT_PERCENTILES)
    out = {"min": float(values.min())}
    out.update({f"p{p:02d}": float(v) for p, v in zip(TRANSIENT_PERCENTILES, q, strict=True)})
    out["max"] = float(values.max())
    return out


@dataclass(frozen=True, slots=True)
class TransientStudyResult:
    """A Monte-Carlo point with the modes and the transient of every sample (spec section 15).

    Attributes
    ----------
    modal
        The modal study of the same samples (identical to :func:`squeal_model.run_study`'s).
    max_duration_s, audible_velocity_m_per_s, perturbation_m
        Each sample's run ends at its first peak or ``max_duration_s``; a sample is audible when
        its peak disc velocity exceeds ``audible_velocity_m_per_s``.
    peak_velocity_m_per_s, first_peak_m, first_peak_time_s, saturated
        Per sample ``(samples,)``: peak disc velocity and first peak until the end of its run,
        and whether it reached its first peak within ``max_duration_s``.
    """

    modal: StudyResult
    max_duration_s: float
    audible_velocity_m_per_s: float
    perturbation_m: float
    peak_velocity_m_per_s: np.ndarray = field(repr=False, compare=False)
    first_peak_m: np.ndarray = field(repr=False, compare=False)
    first_peak_time_s: np.ndarray = field(repr=False, compare=False)
    saturated: np.ndarray = field(repr=False, compare=False)

    @property
    def audible_mask(self) -> np.ndarray:
        """Samples whose peak velocity exceeds the threshold (a run that had not saturated can only grow)."""
        mask: np.ndarray = self.peak_velocity_m_per_s > self.audible_velocity_m_per_s
        return mask

    @property
    def audible(self) -> int:
        """Number of audible samples."""
        return int(self.audible_mask.sum())

    @property
    def unstable_quiet(self) -> int:
        """Samples the modes call unstable that saturate below the threshold (the CEA's over-prediction)."""
        return int((self.modal.unstable_mask & self.saturated & ~self.audible_mask).sum())

    @property
    def unstable_unsaturated(self) -> int:
        """Samples the modes call unstable that had not reached their first peak within the maximum duration."""
        return int((self.modal.unstable_mask & ~self.saturated).sum())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping: the modal study's keys plus ``transient``."""
        from .montecarlo import wilson_interval  # results must not import the engine at module level

        n = self.modal.samples
        sat = self.saturated
        unstable = self.modal.unstable_mask
        d = self.modal.to_dict()
        d["transient"] = {
            "max_duration_s": self.max_duration_s,
            "audible_velocity_m_per_s": self.audible_velocity_m_per_s,
            "perturbation_m": self.perturbation_m,
            "audible": self.audible,
            "audible_fraction": self.audible / n,
            "audible_ci95": list(wilson_interval(self.audible, n)),
            "unstable_quiet": self.unstable_quiet,
            "unstable_unsaturated": self.unstable_unsaturated,
            "stable_audible": int((self.audible_mask & ~unstable).sum()),
            "saturated": int(sat.sum()),
            "peak_velocity_m_per_s": _percentiles(self.peak_velocity_m_per_s[sat]),
            "unstable_peak_velocity_m_per_s": _percentiles(self.peak_velocity_m_per_s[sat & unstable]),
            "unstable_first_peak_m": _percentiles(self.first_peak_m[sat & unstable]),
        }
        return d
