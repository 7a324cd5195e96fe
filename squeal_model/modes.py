"""Complex eigenvalue analysis of the linearised system (spec section 4).

``M q'' + K q = 0`` with ``M = diag(M_d, M_p, J)`` and the non-symmetric ``K``
of the equilibrium's active set. ``K v = lambda M v`` and ``s^2 = -lambda``; each
eigenvalue is one mode, represented by its root ``s = a + j omega`` with
``omega > 0`` (or ``a >= 0`` when ``omega = 0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import non_negative_real
from .params import ModelParams

__all__ = [
    "DEFAULT_INSTABILITY_TOLERANCE",
    "DOF_NAMES",
    "ModesBatch",
    "complex_modes_batch",
    "mass_diagonal",
    "validate_tolerance",
]

DEFAULT_INSTABILITY_TOLERANCE = 1e-6
DOF_NAMES = ("disc", "pad_translation", "pad_tilt")


@dataclass(frozen=True, slots=True)
class ModesBatch:
    """Modes of a batch of systems, sorted by frequency (then growth rate).

    Attributes
    ----------
    frequency_hz
        ``(n, 3)`` ``omega / 2 pi`` (Hz).
    growth_rate_per_s
        ``(n, 3)`` real part ``a`` of ``s`` (1/s); positive grows.
    damping_ratio
        ``(n, 3)`` ``-a / |s|``.
    unstable
        ``(n, 3)`` ``a > tolerance |s|``.
    participation
        ``(n, 3, 3)`` kinetic-energy share of each DOF (disc, pad translation, pad tilt)
        in each mode, or ``None`` when eigenvectors were not requested.
    """

    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray
    damping_ratio: np.ndarray
    unstable: np.ndarray
    participation: np.ndarray | None

    @property
    def system_unstable(self) -> np.ndarray:
        """``(n,)`` whether any mode is unstable."""
        return np.asarray(self.unstable.any(axis=1))


def mass_diagonal(params: ModelParams) -> np.ndarray:
    """``diag(M) = (M_d, M_p, J)``, shape ``(3,)`` (kg, kg, kg m^2)."""
    return np.array([params.disc_mass_kg, params.pad_mass_kg, params.pad_inertia_kg_m2])


def validate_tolerance(tolerance: float) -> float:
    """Check an instability tolerance (a non-negative finite factor)."""
    return non_negative_real("instability_tolerance", tolerance)


def complex_modes_batch(
    params: ModelParams,
    stiffness: np.ndarray,
    *,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    vectors: bool = False,
) -> ModesBatch:
    """Complex modes of ``(s^2 M + K) v = 0`` for a batch of stiffness matrices.

    Parameters
    ----------
    params
        Model parameters (for the mass matrix).
    stiffness
        ``(n, 3, 3)`` stiffness matrices ``K``.
    tolerance
        A mode is unstable when ``a > tolerance |s|``.
    vectors
        Also compute eigenvectors and kinetic-energy participation.

    Returns
    -------
    ModesBatch
    """
    tol = validate_tolerance(tolerance)
    m = mass_diagonal(params)
    A = np.asarray(stiffness, dtype=float) / m[None, :, None]
    if vectors:
        lam, v = np.linalg.eig(A)
    else:
        lam = np.linalg.eigvals(A)
        v = None
    root = np.sqrt(lam.astype(complex))  # principal root, Re >= 0
    omega = root.real  # s = j * root has Im(s) = Re(root) >= 0
    a = -root.imag
    a = np.where(omega == 0.0, np.abs(a), a)
    order = np.lexsort((a, omega), axis=-1)
    omega = np.take_along_axis(omega, order, axis=-1)
    a = np.take_along_axis(a, order, axis=-1)
    modulus = np.hypot(a, omega)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(modulus > 0, -a / np.where(modulus > 0, modulus, 1.0), 0.0)
    participation = None
    if v is not None:
        energy = m[None, :, None] * np.abs(v) ** 2  # (n, dof, mode)
        share = energy / energy.sum(axis=1, keepdims=True)
        participation = np.take_along_axis(share.transpose(0, 2, 1), order[..., None], axis=1)
    return ModesBatch(
        frequency_hz=omega / (2 * np.pi),
        growth_rate_per_s=a,
        damping_ratio=damping,
        unstable=a > tol * modulus,
        participation=participation,
    )
