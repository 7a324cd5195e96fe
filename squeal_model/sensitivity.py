"""Sensitivity of the lock-in pair to the contact stiffness (spec section 13).

For one state (parameters, ``mu``, field) and a pair of modes, the quantity ``Q``
is the pair's growth rate when it is locked in (one of its modes unstable) and
otherwise its frequency gap ``f_upper - f_lower``. Its derivative with respect to
the Young modulus of every cell of column ``j`` (all cells of the column changing
together) is exact: an eigenvalue derivative of the state matrix with its left and
right eigenvectors, holding the active set fixed. It tells where a chamfer, or a
softer or stiffer zone of the pad, moves the pair towards or away from lock-in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg
from scipy.optimize import linear_sum_assignment

from ._checks import non_negative_real
from .analysis import sweep
from .contact import solve_equilibrium_batch
from .errors import InvalidParameterError
from .fields import column_stiffness, homogeneous_field, validate_field
from .modes import (
    DEFAULT_INSTABILITY_TOLERANCE,
    DOF_NAMES,
    ModesBatch,
    complex_modes_batch,
    mass_diagonal,
    state_matrices,
)
from .params import ModelParams

__all__ = ["PAIR_SWEEP_MU", "Sensitivity", "coalescing_pair", "sensitivity", "validate_pair"]

Quantity = Literal["growth_rate", "frequency_gap"]

#: Friction coefficients of the homogeneous sweep that finds the default pair.
PAIR_SWEEP_MU = np.round(np.arange(0, 101) * 0.01, 12)


@dataclass(frozen=True, slots=True)
class Sensitivity:
    """The lock-in quantity of one state and its derivative per column.

    Attributes
    ----------
    mu
        Friction coefficient.
    quantity
        ``"growth_rate"`` when the pair is locked in (``value`` in 1/s), otherwise
        ``"frequency_gap"`` (``value = f_upper - f_lower`` in Hz).
    pair
        Names of the pair's modes (DOF names), as given or as found by
        :func:`coalescing_pair`.
    value
        ``Q`` (1/s or Hz).
    column_sensitivity_per_pa
        ``(nx,)`` ``dQ/dE_j`` (1/s per Pa or Hz per Pa); zero for inactive columns.
    active
        ``(nx,)`` columns in contact (the fixed active set), never a column without springs
        (chamfers and slots, spec section 12).
    modes
        Frequency ranks (0, 1, 2 in frequency order) of the pair's lower and upper mode.
    separation
        ``|s_upper - s_lower| / |s_upper|``: how far the pair is from coalescence,
        where the derivative is singular.
    """

    mu: float
    quantity: Quantity
    pair: tuple[str, str]
    value: float
    column_sensitivity_per_pa: np.ndarray
    active: np.ndarray
    modes: tuple[int, int]
    separation: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping (the ``squeal sensitivity --json`` contract)."""
        return {
            "mu": self.mu,
            "quantity": self.quantity,
            "pair": list(self.pair),
            "value": self.value,
            "column_sensitivity_per_pa": [float(v) for v in self.column_sensitivity_per_pa],
            "active": [bool(a) for a in self.active],
        }


def validate_pair(pair: object) -> tuple[str, str]:
    """Check a pair of mode names: two different names of :data:`~squeal_model.modes.DOF_NAMES`.

    Accepts a sequence of two names or a string ``"a,b"``.
    """
    names = [n.strip() for n in pair.split(",")] if isinstance(pair, str) else pair
    if (
        not isinstance(names, (list, tuple))
        or len(names) != 2
        or not all(isinstance(n, str) and n in DOF_NAMES for n in names)
        or names[0] == names[1]
    ):
        raise InvalidParameterError("pair", f"must be two different mode names of {', '.join(DOF_NAMES)}, got {pair!r}")
    return names[0], names[1]


def _pair_ranks(modes: ModesBatch, i: int, pair: tuple[str, str]) -> tuple[int, int]:
    """Frequency ranks of the pair in sample ``i``: the two modes besides the one of the third DOF.

    The third mode is the one with the largest kinetic-energy share of the DOF the pair
    does not name (e.g. the pad-translation mode for the pair ``disc, pad_tilt``).
    """
    assert modes.participation is not None
    third = next(d for d in range(3) if DOF_NAMES[d] not in pair)
    other = int(np.argmax(modes.participation[i, :, third]))
    lo, hi = (r for r in range(3) if r != other)
    return lo, hi


def _homogeneous_columns(params: ModelParams, n: int) -> np.ndarray:
    k = column_stiffness(params, homogeneous_field(params))
    return np.broadcast_to(k, (n, params.nx))


def coalescing_pair(params: ModelParams, *, tolerance: float = DEFAULT_INSTABILITY_TOLERANCE) -> tuple[str, str]:
    """The pair of modes that coalesces first in the homogeneous ``mu`` sweep (0 to 1, step 0.01).

    The names are those of the tracked branches of the sweep's first lock-in window
    (spec section 14). Without a window in that range, the pair is the two modes that come
    closest in (relative) frequency over the sweep, named by the DOFs other than the
    dominant DOF of the third mode there.
    """
    windows = sweep(params, PAIR_SWEEP_MU, tolerance=tolerance).lock_in
    if windows:
        names = windows[0].modes
        if len(names) == 2 and len(set(names)) == 2 and all(n in DOF_NAMES for n in names):
            return names[0], names[1]
    mus = PAIR_SWEEP_MU
    eq = solve_equilibrium_batch(params, _homogeneous_columns(params, mus.size), mus)
    modes = complex_modes_batch(params, eq.stiffness, tolerance=tolerance, vectors=True)
    assert modes.participation is not None
    f = modes.frequency_hz
    gaps = np.diff(f, axis=1) / f[:, 1:]  # (n, 2) relative gaps of neighbouring modes
    i, lo = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
    other = 2 if lo == 0 else 0
    third = int(np.argmax(modes.participation[i, other]))
    a, b = (name for d, name in enumerate(DOF_NAMES) if d != third)
    return a, b


def sensitivity(
    params: ModelParams,
    *,
    mu: float,
    modulus_pa: np.ndarray | None = None,
    pair: tuple[str, str] | str | None = None,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
) -> Sensitivity:
    """The lock-in quantity ``Q`` of one state and ``dQ/dE_j`` for every column (spec section 13).

    Parameters
    ----------
    params
        Model parameters (damping included).
    mu
        Friction coefficient (>= 0).
    modulus_pa
        ``(nz, nx)`` cell Young moduli (Pa); homogeneous ``E0`` when ``None``.
    pair
        Two mode names of :data:`~squeal_model.modes.DOF_NAMES`; by default
        :func:`coalescing_pair`.
    tolerance
        Instability tolerance of spec section 4.

    Returns
    -------
    Sensitivity

    Raises
    ------
    InvalidParameterError, FieldError, NoContactError, SingularSystemError

    Notes
    -----
    The state matrix ``A = [[0, I], [-M^-1 K, -M^-1 C]]`` has, for a simple eigenvalue
    ``s`` with right and left eigenvectors ``z``, ``y`` (``y^H A = s y^H``),
    ``ds = y^H dA z / y^H z``; with the undamped ``C = 0`` this is
    ``d lambda = u^H dK v / u^H M v`` of ``K v = lambda M v``, ``s^2 = -lambda``. With
    the active set fixed, raising the modulus of every cell of column ``j`` by ``dE``
    raises ``k_j`` by ``dx B / t dE`` and ``K`` by ``dk_j g_j w_j^T``, with
    ``w_j = (1, -1, -x_j)`` (the compression's gradient) and
    ``g_j = (1, -1, -(x_j + mu h))`` (the spring and friction forces' directions). So
    ``ds_j = -(dx B / t) (y_2^H M^-1 g_j)(w_j^T z_1) / y^H z`` for the velocity part
    ``y_2`` of ``y`` and the displacement part ``z_1`` of ``z``. ``dQ`` is ``Re ds`` of
    the pair's growing mode when locked, else ``(Im ds_upper - Im ds_lower) / 2 pi``.
    """
    mu_value = non_negative_real("mu", mu, what="friction coefficient")
    names = coalescing_pair(params, tolerance=tolerance) if pair is None else validate_pair(pair)
    E = homogeneous_field(params) if modulus_pa is None else validate_field(modulus_pa, params)
    k = column_stiffness(params, E)[None, :]
    eq = solve_equilibrium_batch(params, k, mu_value)
    modes = complex_modes_batch(params, eq.stiffness, tolerance=tolerance, vectors=True)
    lo, hi = _pair_ranks(modes, 0, names)
    s_modes = modes.growth_rate_per_s[0] + 2j * np.pi * modes.frequency_hz[0]

    # Left and right eigenvectors of the state matrix, matched to the sorted modes.
    A = state_matrices(params, eq.stiffness)[0]
    s6, y, z = scipy.linalg.eig(A, left=True, right=True)
    _, match = linear_sum_assignment(np.abs(s_modes[:, None] - s6[None, :]))

    x = params.column_x_m
    muh = mu_value * params.friction_arm_m
    w = np.stack([np.ones_like(x), -np.ones_like(x), -x], axis=1)  # (nx, 3)
    g = np.stack([np.ones_like(x), -np.ones_like(x), -(x + muh)], axis=1)
    dk_de = params.dx_m * params.pad_width_m / params.pad_thickness_m
    m = mass_diagonal(params)

    def root_derivative(rank: int) -> np.ndarray:
        r = match[rank]
        yr, zr = y[:, r], z[:, r]
        left = g @ (np.conj(yr[3:]) / m)  # y_2^H M^-1 g_j
        right = w @ zr[:3]
        derivative: np.ndarray = -dk_de * left * right / np.vdot(yr, zr)
        return derivative

    locked = bool(modes.unstable[0, lo] or modes.unstable[0, hi])
    if locked:
        grow = lo if modes.growth_rate_per_s[0, lo] >= modes.growth_rate_per_s[0, hi] else hi
        quantity: Quantity = "growth_rate"
        value = float(modes.growth_rate_per_s[0, grow])
        derivative = root_derivative(grow).real
    else:
        quantity = "frequency_gap"
        value = float(modes.frequency_hz[0, hi] - modes.frequency_hz[0, lo])
        derivative = (root_derivative(hi).imag - root_derivative(lo).imag) / (2 * np.pi)
    cols = np.arange(params.nx)
    active = (cols >= eq.start[0]) & (cols < eq.stop[0]) & params.spring_columns  # spec section 12
    return Sensitivity(
        mu=mu_value,
        quantity=quantity,
        pair=names,
        value=value,
        column_sensitivity_per_pa=np.where(active, derivative, 0.0),
        active=active,
        modes=(lo, hi),
        separation=float(abs(s_modes[hi] - s_modes[lo]) / abs(s_modes[hi])),
    )
