"""Single analyses and friction sweeps with tracked branches and lock-in location (spec sections 3, 4, 14)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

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
from .tracking import branch_names, match_modes

__all__ = ["SWEEP_CHUNK", "analyse", "analyse_many", "locate_lock_in", "mu_grid", "sweep"]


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

    def vectors_at(self, mus: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        modes = self.modes(mus, vectors=True)[1]
        assert modes.vectors is not None
        return modes.vectors, modes.frequency_hz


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
        of ``precision``.
    progress
        Called as ``progress(done, total)`` after each batch of :data:`SWEEP_CHUNK` points.

    Returns
    -------
    Sweep
        Per-point arrays (no pressure maps: a sweep keeps only what it reports), the
        branches of spec section 14 and each lock-in window ``[mu_start, mu_end]``.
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
    perm = match_modes(mass_diagonal(params), mus, vectors, out["frequency_hz"], check.vectors_at)
    del vectors
    branch_mode = np.empty((n, 3), dtype=np.int64)
    current = [0, 1, 2]
    branch_mode[0] = current
    for t, row in enumerate(perm.tolist(), start=1):
        current = [row[c] for c in current]
        branch_mode[t] = current
    names = branch_names(out["participation"][0])
    windows = _windows(mus, out, branch_mode, names, check, p)
    return Sweep(mu=mus, branch_names=names, branch_mode=branch_mode, lock_in=tuple(windows), **out)


def _coalescing_branches(
    i: int, out: dict[str, np.ndarray], branch_mode: np.ndarray, names: tuple[str, ...]
) -> tuple[str, ...]:
    """The two branches locked at unstable point ``i``: the fastest-growing mode and its nearest in frequency."""
    f, g = out["frequency_hz"][i], out["growth_rate_per_s"][i]
    u = int(np.argmax(g))
    partner = min((k for k in range(3) if k != u), key=lambda k: (abs(f[k] - f[u]), k))
    branch_of_mode = {int(branch_mode[i, b]): name for b, name in enumerate(names)}
    pair = {branch_of_mode[u], branch_of_mode[partner]}
    return tuple(n for n in DOF_NAMES if n in pair)


def _windows(
    mus: np.ndarray,
    out: dict[str, np.ndarray],
    branch_mode: np.ndarray,
    names: tuple[str, ...],
    check: _Stability,
    precision: float,
) -> list[LockInWindow]:
    flags = out["unstable"]
    edges = np.flatnonzero(np.diff(np.concatenate([[False], flags, [False]]).astype(np.int8)))
    windows = []
    n = mus.size
    for i, stop in zip(edges[::2], edges[1::2], strict=True):
        j = int(stop) - 1
        i = int(i)
        start = float(mus[i]) if i == 0 else _lattice_edge(check.unstable_at, mus[i - 1], mus[i], precision)
        end = float(mus[j]) if j + 1 == n else _lattice_edge(check.unstable_at, mus[j + 1], mus[j], precision)
        windows.append(
            LockInWindow(
                mu_start=start,
                mu_end=end,
                modes=_coalescing_branches(i, out, branch_mode, names),
                open_start=i == 0,
                open_end=j + 1 == n,
            )
        )
    return windows
