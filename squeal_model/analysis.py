"""Single analyses and friction sweeps with tracked branches and lock-in location (spec sections 3, 4, 14)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ._checks import non_negative_real, real
from .contact import EquilibriumBatch, solve_equilibrium_batch
from .errors import InvalidParameterError
from .fields import column_stiffness, homogeneous_field, validate_field
from .modes import (
    DEFAULT_INSTABILITY_TOLERANCE,
    DOF_NAMES,
    ModesBatch,
    complex_modes_batch,
    mass_diagonal,
    validate_tolerance,
)
from .params import ModelParams
from .results import Analysis, Equilibrium, LockInWindow, Mode, Sweep
from .tracking import branch_names, match_across, match_modes

__all__ = ["NARROWEST", "SWEEP_CHUNK", "analyse", "analyse_many", "locate_lock_in", "mu_grid", "sweep"]


def _validate_mu(mu: float) -> float:
    return non_negative_real("mu", mu, what="friction coefficient")


def analyse_many(
    params: ModelParams,
    mu: Sequence[float] | np.ndarray,
    *,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
) -> list[Analysis]:
    """Analyse one stiffness field at several friction coefficients in one batch.

    Parameters
    ----------
    params
        Model parameters.
    mu
        Friction coefficients.
    modulus_pa
        ``(nz, nx)`` cell Young moduli (Pa); homogeneous ``E0`` when ``None``.
    tolerance
        Instability tolerance of spec section 4.

    Returns
    -------
    list of Analysis
        One per friction coefficient, in the given order.
    """
    mus = np.array([_validate_mu(m) for m in mu], dtype=float)
    E = homogeneous_field(params) if modulus_pa is None else validate_field(modulus_pa, params)
    k = column_stiffness(params, E)
    n = mus.size
    eq = solve_equilibrium_batch(params, np.broadcast_to(k, (n, params.nx)), mus)
    modes = complex_modes_batch(params, eq.stiffness, tolerance=tolerance, vectors=True)
    assert modes.participation is not None
    x = params.column_x_m
    springs = params.spring_columns
    contact = eq.contact_columns(params)
    out = []
    for i in range(n):
        q = eq.q[i]
        delta = q[0] - q[1] - x * q[2]
        open_ = np.ones(params.nx, dtype=bool)
        open_[eq.start[i] : eq.stop[i]] = False
        open_ |= ~springs  # chamfers and slots carry no pressure (spec section 12)
        pressure = E * np.where(open_, 0.0, delta)[None, :] / params.pad_thickness_m
        equilibrium = Equilibrium(
            q=q.copy(),
            active_start=int(eq.start[i]),
            active_stop=int(eq.stop[i]),
            normal_force_n=float(eq.normal_force_n[i]),
            contact_length_m=float(contact[i] * params.dx_m),
            compression_m=delta,
            pressure_pa=pressure,
            stiffness=eq.stiffness[i].copy(),
        )
        mode_list = tuple(
            Mode(
                frequency_hz=float(modes.frequency_hz[i, k_]),
                growth_rate_per_s=float(modes.growth_rate_per_s[i, k_]),
                damping_ratio=float(modes.damping_ratio[i, k_]),
                unstable=bool(modes.unstable[i, k_]),
                participation={name: float(modes.participation[i, k_, d]) for d, name in enumerate(DOF_NAMES)},
            )
            for k_ in range(3)
        )
        out.append(Analysis(mu=float(mus[i]), equilibrium=equilibrium, modes=mode_list))
    return out


def analyse(
    params: ModelParams,
    *,
    mu: float,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
) -> Analysis:
    """Static equilibrium and complex modes of one configuration.

    Parameters
    ----------
    params
        Model parameters.
    mu
        Friction coefficient (>= 0).
    modulus_pa
        ``(nz, nx)`` cell Young moduli (Pa); homogeneous ``E0`` when ``None``.
    tolerance
        Instability tolerance of spec section 4.

    Raises
    ------
    InvalidParameterError, FieldError, NoContactError, SingularSystemError
    """
    return analyse_many(params, [mu], modulus_pa=modulus_pa, tolerance=tolerance)[0]


def mu_grid(start: float, stop: float, step: float) -> np.ndarray:
    """Friction coefficients ``start, start + step, ..., stop`` (``stop`` included when on the grid)."""
    for name, value in (("mu_start", start), ("mu_stop", stop), ("mu_step", step)):
        if not np.isfinite(value):
            raise InvalidParameterError(name, f"must be finite, got {value}")
    if start < 0:
        raise InvalidParameterError("mu_start", f"must be >= 0, got {start}")
    if step <= 0:
        raise InvalidParameterError("mu_step", f"must be positive, got {step}")
    if stop < start:
        raise InvalidParameterError("mu_stop", f"must be >= mu_start ({start}), got {stop}")
    ratio = (stop - start) / step
    if not np.isfinite(ratio) or ratio > 100_000:
        raise InvalidParameterError("mu_step", f"{step:g} gives more than 100000 points from {start:g} to {stop:g}")
    count = int(np.floor(ratio + 1e-9)) + 1
    return np.round(start + step * np.arange(count), 12)


def _lattice_index(x: float, precision: float, *, up: bool) -> int:
    """Index of the multiple of ``precision`` at ``x`` (within round-off), else the next one up or down."""
    r = x / precision
    n = round(r)
    if abs(r - n) <= 1e-6:
        return int(n)
    return math.ceil(r) if up else math.floor(r)


def _lattice_edge(unstable_at: Callable[[float], bool], stable: float, unstable: float, precision: float) -> float:
    """The unstable multiple of ``precision`` next to the stable side, bisected on that lattice.

    The result depends only on where the stability changes, not on the bracket it starts
    from, so window edges do not depend on a sweep's step.
    """
    rising = unstable > stable  # the unstable side is the upper end of the bracket
    lo = _lattice_index(min(stable, unstable), precision, up=False)
    hi = _lattice_index(max(stable, unstable), precision, up=True)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if unstable_at(mid * precision) == rising:
            hi = mid
        else:
            lo = mid
    return round((hi if rising else lo) * precision, 12)


def _validate_precision(precision: float) -> float:
    value = real("precision", precision)
    if value < 1e-12:
        raise InvalidParameterError("precision", f"must be at least 1e-12, got {value:g}")
    return value


class _Stability:
    """Stability and eigenvectors of one field at any friction coefficient (no pressure maps)."""

    def __init__(self, params: ModelParams, k: np.ndarray, tolerance: float) -> None:
        self.params, self.k, self.tolerance = params, k, tolerance

    def modes(self, mus: np.ndarray, *, vectors: bool) -> tuple[EquilibriumBatch, ModesBatch]:
        mus = np.asarray(mus, dtype=float)
        eq = solve_equilibrium_batch(self.params, np.broadcast_to(self.k, (mus.size, self.params.nx)), mus)
        return eq, complex_modes_batch(self.params, eq.stiffness, tolerance=self.tolerance, vectors=vectors)

    def unstable_at(self, mu: float) -> bool:
        return bool(self.modes(np.array([mu]), vectors=False)[1].system_unstable[0])

    def roots_at(self, mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        modes = self.modes(mus, vectors=True)[1]
        assert modes.vectors is not None
        return modes.vectors, modes.growth_rate_per_s + 2j * np.pi * modes.frequency_hz


def locate_lock_in(
    params: ModelParams,
    mu_stable: float,
    mu_unstable: float,
    *,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    precision: float = 1e-4,
) -> float:
    """The critical friction coefficient between a stable and an unstable ``mu``.

    Returns the unstable multiple of ``precision`` next to the stable side (found by
    bisection on the multiples of ``precision``), so that the result does not depend
    on the bracket given.
    """
    p = _validate_precision(precision)
    E = homogeneous_field(params) if modulus_pa is None else validate_field(modulus_pa, params)
    check = _Stability(params, column_stiffness(params, E), validate_tolerance(tolerance))
    return _lattice_edge(check.unstable_at, float(mu_stable), float(mu_unstable), p)


#: Friction coefficients analysed per batch of a sweep (bounds its working memory).
SWEEP_CHUNK = 2048


def _validate_mus(mu: Sequence[float] | np.ndarray) -> np.ndarray:
    try:
        mus = np.asarray(mu, dtype=float).ravel()
    except (TypeError, ValueError):
        mus = np.array([_validate_mu(m) for m in mu], dtype=float)  # names the bad value
    bad = np.flatnonzero(~(np.isfinite(mus) & (mus >= 0)))
    if bad.size:
        _validate_mu(float(mus[bad[0]]))
    return mus


def sweep(
    params: ModelParams,
    mu: Sequence[float] | np.ndarray,
    *,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    precision: float = 1e-4,
    progress: Callable[[int, int], None] | None = None,
) -> Sweep:
    """Analyse a friction sweep, track its mode branches and locate its lock-in windows.

    Parameters
    ----------
    params
        Model parameters.
    mu
        Increasing friction coefficients.
    modulus_pa
        ``(nz, nx)`` cell Young moduli (Pa); homogeneous when ``None``.
    tolerance
        Instability tolerance.
    precision
        Lattice of the window edges: each edge is the first (or last) unstable multiple
        of ``precision``. Windows are found on the multiples of 1e-4 (:data:`NARROWEST`)
        whatever the step; a ``precision`` coarser than that is divided into a step of at
        most 1e-4, on which the edges are then reported.
    progress
        Called as ``progress(done, total)`` after each batch of :data:`SWEEP_CHUNK` points.

    Returns
    -------
    Sweep
        Per-point arrays (no pressure maps: a sweep keeps only what it reports), the
        branches of spec section 14 and each lock-in window ``[mu_start, mu_end]``.

    Notes
    -----
    Spec section 14: windows and stable gaps at least 1e-4 wide are found at any step, the
    branches are continuous (:mod:`squeal_model.tracking`), and through an undamped window
    the branches leaving it are matched to those entering it by the MAC between the stable
    lattice points just outside it, so that windows, names and branches are those of a
    sweep of step 1e-5.
    """
    p = _validate_precision(precision)
    tol = validate_tolerance(tolerance)
    mus = _validate_mus(mu)
    if mus.size == 0:
        raise InvalidParameterError("mu", "the sweep needs at least one friction coefficient")
    if np.any(np.diff(mus) <= 0):
        raise InvalidParameterError("mu", "friction coefficients of a sweep must increase")
    E = homogeneous_field(params) if modulus_pa is None else validate_field(modulus_pa, params)
    k = column_stiffness(params, E)
    column_max = E.max(axis=0) * params.spring_columns / params.pad_thickness_m
    check = _Stability(params, k, tol)
    n = mus.size
    out = {
        "unstable": np.empty(n, dtype=bool),
        "normal_force_n": np.empty(n),
        "contact_length_m": np.empty(n),
        "max_pressure_pa": np.empty(n),
        "active_start": np.empty(n, dtype=np.int64),
        "active_stop": np.empty(n, dtype=np.int64),
        "frequency_hz": np.empty((n, 3)),
        "growth_rate_per_s": np.empty((n, 3)),
        "damping_ratio": np.empty((n, 3)),
        "mode_unstable": np.empty((n, 3), dtype=bool),
        "participation": np.empty((n, 3, 3)),
    }
    vectors = np.empty((n, 3, 3), dtype=complex)
    x = params.column_x_m
    columns = np.arange(params.nx)
    for a in range(0, n, SWEEP_CHUNK):
        b = min(n, a + SWEEP_CHUNK)
        eq, modes = check.modes(mus[a:b], vectors=True)
        assert modes.participation is not None and modes.vectors is not None
        delta = eq.q[:, :1] - eq.q[:, 1:2] - x[None, :] * eq.q[:, 2:3]
        active = (columns >= eq.start[:, None]) & (columns < eq.stop[:, None])
        out["max_pressure_pa"][a:b] = np.maximum(np.where(active, column_max * delta, 0.0).max(axis=1), 0.0)
        out["unstable"][a:b] = modes.system_unstable
        out["normal_force_n"][a:b] = eq.normal_force_n
        out["contact_length_m"][a:b] = eq.contact_columns(params) * params.dx_m
        out["active_start"][a:b] = eq.start
        out["active_stop"][a:b] = eq.stop
        out["frequency_hz"][a:b] = modes.frequency_hz
        out["growth_rate_per_s"][a:b] = modes.growth_rate_per_s
        out["damping_ratio"][a:b] = modes.damping_ratio
        out["mode_unstable"][a:b] = modes.unstable
        out["participation"][a:b] = modes.participation
        vectors[a:b] = modes.vectors
        if progress is not None:
            progress(b, n)
    roots = out["growth_rate_per_s"] + 2j * np.pi * out["frequency_hz"]
    found = _scan_windows(check, mus, out["unstable"], p)
    branch_mode, at_start = _track(params, check, mus, vectors, roots, out["unstable"], found)
    del vectors
    names = branch_names(out["participation"][0])
    windows = [
        LockInWindow(
            mu_start=w.start,
            mu_end=w.end,
            modes=_coalescing_branches(at_start[i], names),
            open_start=w.open_start,
            open_end=w.open_end,
        )
        for i, w in enumerate(found)
    ]
    return Sweep(mu=mus, branch_names=names, branch_mode=branch_mode, lock_in=tuple(windows), **out)


#: Lock-in windows and stable gaps between them at least this wide in ``mu`` are found whatever the
#: sweep's step (spec section 14): stability is known on a lattice at most this fine.
NARROWEST = 1e-4


def _scan_step(precision: float) -> float:
    """Step of the stability lattice: a multiple or an integer fraction of ``precision``, at most :data:`NARROWEST`."""
    if precision <= NARROWEST:
        return precision * math.floor(NARROWEST / precision * (1 + 1e-9))
    return precision / math.ceil(precision / NARROWEST * (1 - 1e-9))


@dataclass(frozen=True, slots=True)
class _Found:
    """A window found on the lattice: its ends, and the stable points just outside (``nan`` if open)."""

    start: float
    end: float
    open_start: bool
    open_end: bool
    before: float
    after: float


def _scan_windows(check: _Stability, mus: np.ndarray, flags: np.ndarray, precision: float) -> list[_Found]:
    """The lock-in windows: runs of unstable points of the sweep's ends and the lattice between.

    Every multiple of the lattice step (:func:`_scan_step`) inside the sweep's range is analysed
    (grid points that are lattice points are reused), so that a window or a gap at least
    :data:`NARROWEST` wide is found at any step. Edges are the first and last unstable points of
    each run; with a ``precision`` finer than the lattice they are bisected on its multiples.
    """
    d = _scan_step(precision)
    first, last = float(mus[0]), float(mus[-1])
    lo, hi = math.ceil(first / d - 1e-9), math.floor(last / d + 1e-9)
    lattice = np.round(np.arange(lo, hi + 1) * d, 12)
    lattice = lattice[(lattice > first + 1e-9 * d) & (lattice < last - 1e-9 * d)]
    at = np.minimum(np.searchsorted(mus, lattice - 1e-9 * d), mus.size - 1)  # first grid point not below
    near = np.abs(mus[at] - lattice) <= 1e-9 * d  # a grid point is this lattice point: reuse its flag
    lattice_flags = np.empty(lattice.size, dtype=bool)
    lattice_flags[near] = flags[at[near]]
    todo = np.flatnonzero(~near)
    for a in range(0, todo.size, SWEEP_CHUNK):
        idx = todo[a : a + SWEEP_CHUNK]
        lattice_flags[idx] = check.modes(lattice[idx], vectors=False)[1].system_unstable
    if mus.size == 1:
        points, unstable = mus[:1], flags[:1]
    else:
        points = np.concatenate([[first], lattice, [last]])
        unstable = np.concatenate([flags[:1], lattice_flags, flags[-1:]])
    edges = np.flatnonzero(np.diff(np.concatenate([[False], unstable, [False]]).astype(np.int8)))
    bisect = precision < d
    found = []
    for i, stop in zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True):
        j = stop - 1
        if i == 0:
            start, before = first, math.nan
        else:
            start = _lattice_edge(check.unstable_at, points[i - 1], points[i], precision) if bisect else points[i]
            before = max(float(points[i - 1]), round(start - (precision if bisect else d), 12))
        if stop == points.size:
            end, after = last, math.nan
        else:
            end = _lattice_edge(check.unstable_at, points[j + 1], points[j], precision) if bisect else points[j]
            after = min(float(points[j + 1]), round(end + (precision if bisect else d), 12))
        found.append(_Found(float(start), float(end), i == 0, stop == points.size, before, after))
    return found


def _track(
    params: ModelParams,
    check: _Stability,
    mus: np.ndarray,
    vectors: np.ndarray,
    roots: np.ndarray,
    flags: np.ndarray,
    found: list[_Found],
) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """The branches at the sweep's points, and the modes at each window's start.

    The points tracked are the sweep's and, for each window, its ends and the stable points
    just outside it (so that what the branches do there does not depend on the step). Through
    an undamped window with both ends inside the sweep, the branches leaving it are matched to
    those entering it by the MAC between those stable points (spec section 14): the match of the
    window's last unclear interval (its exit coalescence) is set so that the match across the
    window is that one.

    Returns ``(n, 3)`` branch modes and, per window, ``(branch modes, frequencies, growth rates)``
    at its start.
    """
    extra_mu = np.array(sorted({m for w in found for m in (w.before, w.start, w.end, w.after) if math.isfinite(m)}))
    if extra_mu.size:
        pos = np.searchsorted(mus, extra_mu)
        hit = (np.abs(mus[np.minimum(pos, mus.size - 1)] - extra_mu) <= 1e-12) | (
            np.abs(mus[np.maximum(pos - 1, 0)] - extra_mu) <= 1e-12
        )
        extra_mu = extra_mu[~hit]
    if extra_mu.size:
        _, modes = check.modes(extra_mu, vectors=True)
        assert modes.vectors is not None
        extra_roots = modes.growth_rate_per_s + 2j * np.pi * modes.frequency_hz
        order = np.argsort(np.concatenate([mus, extra_mu]), kind="stable")
        q_mu = np.concatenate([mus, extra_mu])[order]
        q_vectors = np.concatenate([vectors, modes.vectors])[order]
        q_roots = np.concatenate([roots, extra_roots])[order]
        q_flags = np.concatenate([flags, modes.system_unstable])[order]
        grid_at = np.empty(mus.size, dtype=np.int64)
        grid_at[order[order < mus.size]] = np.flatnonzero(order < mus.size)
    else:
        q_mu, q_vectors, q_roots, q_flags = mus, vectors, roots, flags
        grid_at = np.arange(mus.size)
    mass = mass_diagonal(params)
    perm, clear = match_modes(mass, q_mu, q_vectors, q_roots, check.roots_at)
    if not params.damped:
        for w in found:
            if not (math.isfinite(w.before) and math.isfinite(w.after)):
                continue
            lo, hi = (int(np.argmin(np.abs(q_mu - m))) for m in (w.before, w.after))
            _match_through(perm, clear, q_flags, lo, hi, match_across(mass, q_vectors[lo], q_vectors[hi]))
    q_branch = np.empty((q_mu.size, 3), dtype=np.int64)
    current = np.arange(3)
    q_branch[0] = current
    start = 1
    for t in np.flatnonzero((perm != np.arange(3)).any(axis=1)).tolist():  # the branches change modes only here
        q_branch[start : t + 1] = current
        current = perm[t][current]
        start = t + 1
    q_branch[start:] = current
    at_start = []
    for w in found:
        k = int(np.argmin(np.abs(q_mu - w.start)))
        at_start.append((q_branch[k], q_roots[k].imag / (2 * np.pi), q_roots[k].real))
    return q_branch[grid_at], at_start


def _match_through(
    perm: np.ndarray, clear: np.ndarray, flags: np.ndarray, lo: int, hi: int, across: np.ndarray
) -> None:
    """Set the exit of the window between points ``lo`` and ``hi`` so that the match across it is ``across``."""
    composed = np.arange(3)
    for t in range(lo, hi):
        composed = perm[t][composed]
    if (composed == across).all():
        return
    inside = [t for t in range(lo, hi) if flags[t]]
    unclear = [t for t in range(lo, hi) if not clear[t] and t >= (inside[-1] if inside else lo)]
    exit_ = unclear[-1] if unclear else (inside[-1] if inside else hi - 1)
    before = np.arange(3)  # modes of point lo -> modes of point exit_
    for t in range(lo, exit_):
        before = perm[t][before]
    after = np.arange(3)  # modes of point exit_ + 1 -> modes of point hi
    for t in range(exit_ + 1, hi):
        after = perm[t][after]
    inverse_after = np.argsort(after)
    fixed = np.empty(3, dtype=np.int64)
    fixed[before] = inverse_after[across]
    perm[exit_] = fixed


def _coalescing_branches(at: tuple[np.ndarray, np.ndarray, np.ndarray], names: tuple[str, ...]) -> tuple[str, ...]:
    """The two branches locked at a window's start: the fastest-growing mode and its nearest in frequency."""
    branch_mode, f, g = at
    u = int(np.argmax(g))
    partner = min((k for k in range(3) if k != u), key=lambda k: (abs(f[k] - f[u]), k))
    branch_of_mode = {int(branch_mode[b]): name for b, name in enumerate(names)}
    pair = {branch_of_mode[u], branch_of_mode[partner]}
    return tuple(n for n in DOF_NAMES if n in pair)
