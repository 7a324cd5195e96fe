"""Single analyses and friction sweeps with lock-in location (spec sections 3, 4)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ._checks import non_negative_real
from .contact import solve_equilibrium_batch
from .errors import InvalidParameterError
from .fields import column_stiffness, homogeneous_field, validate_field
from .modes import DEFAULT_INSTABILITY_TOLERANCE, DOF_NAMES, complex_modes_batch
from .params import ModelParams
from .results import Analysis, Equilibrium, LockInWindow, Mode, Sweep

__all__ = ["analyse", "analyse_many", "locate_lock_in", "mu_grid", "sweep"]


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


def _coalescing_modes(point: Analysis) -> tuple[str, ...]:
    """Names (dominant DOF) of the two modes closest in frequency."""
    f = [m.frequency_hz for m in point.modes]
    gaps = [abs(f[1] - f[0]), abs(f[2] - f[1])]
    i = int(np.argmin(gaps))
    pair = (point.modes[i], point.modes[i + 1])
    names = [m.dominant_dof for m in pair]
    if names[0] == names[1]:
        names = [f"mode{i + 1}", f"mode{i + 2}"]
    return tuple(sorted(names, key=DOF_NAMES.index) if all(n in DOF_NAMES for n in names) else names)


def locate_lock_in(
    params: ModelParams,
    mu_stable: float,
    mu_unstable: float,
    *,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    precision: float = 1e-4,
) -> float:
    """Bisect the critical friction coefficient between a stable and an unstable ``mu``.

    Returns the unstable end of the final bracket, whose width is below ``precision``.
    """
    if not (np.isfinite(precision) and precision >= 1e-12):
        raise InvalidParameterError("precision", f"must be at least 1e-12, got {precision:g}")
    lo, hi = float(mu_stable), float(mu_unstable)
    for _ in range(200):
        if abs(hi - lo) <= precision:
            break
        mid = 0.5 * (lo + hi)
        if analyse(params, mu=mid, modulus_pa=modulus_pa, tolerance=tolerance).unstable:
            hi = mid
        else:
            lo = mid
    return hi


def sweep(
    params: ModelParams,
    mu: Sequence[float] | np.ndarray,
    *,
    modulus_pa: np.ndarray | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    precision: float = 1e-4,
) -> Sweep:
    """Analyse a friction sweep and locate its lock-in windows.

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
        Width of the bisection bracket at each critical friction coefficient.

    Returns
    -------
    Sweep
        The analyses and each lock-in window ``[mu_start, mu_end]``, whose edges are
        the critical friction coefficients to ``precision``.
    """
    if not (np.isfinite(precision) and precision >= 1e-12):
        raise InvalidParameterError("precision", f"must be at least 1e-12, got {precision:g}")
    mus = np.asarray(mu, dtype=float)
    if mus.size == 0:
        raise InvalidParameterError("mu", "the sweep needs at least one friction coefficient")
    if np.any(np.diff(mus) <= 0):
        raise InvalidParameterError("mu", "friction coefficients of a sweep must increase")
    points = analyse_many(params, mus, modulus_pa=modulus_pa, tolerance=tolerance)
    flags = [p.unstable for p in points]
    windows = []
    i = 0
    while i < len(points):
        if not flags[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(points) and flags[j + 1]:
            j += 1

        def edge(stable: float, unstable: float) -> float:
            return locate_lock_in(
                params, stable, unstable, modulus_pa=modulus_pa, tolerance=tolerance, precision=precision
            )

        if i > 0:
            start = edge(mus[i - 1], mus[i])
            names = _coalescing_modes(points[i - 1])
        else:
            start = float(mus[i])
            names = _coalescing_modes(points[j + 1]) if j + 1 < len(points) else _coalescing_modes(points[i])
        end = edge(mus[j + 1], mus[j]) if j + 1 < len(points) else float(mus[j])
        windows.append(
            LockInWindow(
                mu_start=start,
                mu_end=end,
                modes=names,
                open_start=i == 0,
                open_end=j + 1 == len(points),
            )
        )
        i = j + 1
    return Sweep(points=tuple(points), lock_in=tuple(windows))
