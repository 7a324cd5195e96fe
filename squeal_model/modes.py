"""Complex eigenvalue analysis of the linearised system (spec sections 4 and 10).

``M q'' + C q' + K q = 0`` with ``M = diag(M_d, M_p, J)``, the non-symmetric ``K``
of the equilibrium's active set and the viscous damping ``C = diag(c_d, c_p, c_phi)``
of the damping ratios (zero by default).

Undamped (section 4): ``K v = lambda M v`` and ``s^2 = -lambda``; each eigenvalue is
one mode, represented by its root ``s = a + j omega`` with ``omega > 0`` (or
``a >= 0`` when ``omega = 0``). Damped (section 10): the six roots of
``det(s^2 M + s C + K) = 0`` are the eigenvalues of the state matrix
``[[0, I], [-M^-1 K, -M^-1 C]]``; each conjugate pair is one mode, represented by
its root with ``Im s >= 0`` (of two real roots, the larger). With every damping
ratio zero the undamped path runs, so the paper's model is reproduced bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import non_negative_real
from ._threads import Threads, run_split
from .contact import _support_terms
from .params import ModelParams

__all__ = [
    "DEFAULT_INSTABILITY_TOLERANCE",
    "DOF_NAMES",
    "ModesBatch",
    "complex_modes_batch",
    "damping_diagonal",
    "mass_diagonal",
    "state_matrices",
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
    vectors
        ``(n, 3, 3)`` complex displacement eigenvectors ``v[:, dof, mode]`` in the modes'
        order (not normalised), or ``None`` when not requested; mode tracking compares
        them (spec section 14).
    """

    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray
    damping_ratio: np.ndarray
    unstable: np.ndarray
    participation: np.ndarray | None
    vectors: np.ndarray | None = None

    @property
    def system_unstable(self) -> np.ndarray:
        """``(n,)`` whether any mode is unstable."""
        return np.asarray(self.unstable.any(axis=1))


def mass_diagonal(params: ModelParams) -> np.ndarray:
    """``diag(M) = (M_d, M_p, J)``, shape ``(3,)`` (kg, kg, kg m^2)."""
    return np.array([params.disc_mass_kg, params.pad_mass_kg, params.pad_inertia_kg_m2])


def damping_diagonal(params: ModelParams) -> np.ndarray:
    """``diag(C) = (c_d, c_p, c_phi)`` of the damping ratios, shape ``(3,)`` (N s/m, N s/m, N m s).

    Notes
    -----
    Spec section 10: ``c_d = 2 zeta_d sqrt(K_d M_d)``, ``c_p = 2 zeta_p sqrt((Ks + S0h) M_p)``,
    ``c_phi = 2 zeta_phi sqrt((Ksxx + S2h) J)``, with ``S0h = sum_j k_h`` and
    ``S2h = sum_j k_h x_j^2`` over all ``nx`` columns of the homogeneous pad
    (``k_h = E0 dx B / t``): fixed numbers, independent of ``mu``, of the field and of
    the active set.
    """
    ks, _, ksxx = _support_terms(params)
    k_h = params.homogeneous_column_stiffness_n_per_m
    s0h = k_h * params.nx
    s2h = k_h * float(np.sum(params.column_x_m**2))
    m = mass_diagonal(params)
    stiffness = np.array([params.disc_stiffness_n_per_m, ks + s0h, ksxx + s2h])
    zeta = np.array([params.disc_damping_ratio, params.pad_damping_ratio, params.tilt_damping_ratio])
    damping: np.ndarray = 2.0 * zeta * np.sqrt(stiffness * m)
    return damping


def state_matrices(params: ModelParams, stiffness: np.ndarray) -> np.ndarray:
    """State matrices ``[[0, I], [-M^-1 K, -M^-1 C]]`` of ``x = (q, q')``, shape ``(n, 6, 6)``.

    Parameters
    ----------
    params
        Model parameters (mass and damping matrices).
    stiffness
        ``(n, 3, 3)`` stiffness matrices ``K``.
    """
    K = np.asarray(stiffness, dtype=float)
    m = mass_diagonal(params)
    A = np.zeros((K.shape[0], 6, 6))
    A[:, 0, 3] = A[:, 1, 4] = A[:, 2, 5] = 1.0
    A[:, 3:, :3] = -K / m[None, :, None]
    A[:, 3:, 3:] = -np.diag(damping_diagonal(params) / m)[None]
    return A


def _damped_roots(params: ModelParams, stiffness: np.ndarray, vectors: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """One root ``s`` per mode of ``det(s^2 M + s C + K) = 0``, ``(n, 3)``, and its ``(n, 3, 3)`` vectors.

    Of the six eigenvalues of the state matrix, the three with the largest ``Im s``
    (ties: largest ``Re s``) are kept: the upper halves of the conjugate pairs, and of
    two real roots the larger. Vectors are the displacement parts ``(n, dof, mode)``.
    """
    A = state_matrices(params, stiffness)
    if vectors:
        s6, z = np.linalg.eig(A)
    else:
        s6, z = np.linalg.eigvals(A), None
    keep = np.lexsort((-s6.real, -s6.imag), axis=-1)[:, :3]
    s = np.take_along_axis(s6, keep, axis=-1)
    v = None if z is None else np.take_along_axis(z[:, :3, :], keep[:, None, :], axis=-1)
    return s, v


def validate_tolerance(tolerance: float) -> float:
    """Check an instability tolerance (a non-negative finite factor)."""
    return non_negative_real("instability_tolerance", tolerance)


def complex_modes_batch(
    params: ModelParams,
    stiffness: np.ndarray,
    *,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    vectors: bool = False,
    threads: Threads | None = None,
) -> ModesBatch:
    """Complex modes of ``(s^2 M + s C + K) v = 0`` for a batch of stiffness matrices.

    Parameters
    ----------
    params
        Model parameters (mass matrix and damping ratios; ``C = 0`` unless
        :attr:`ModelParams.damped`).
    stiffness
        ``(n, 3, 3)`` stiffness matrices ``K``.
    tolerance
        A mode is unstable when ``a > tolerance |s|``.
    vectors
        Also compute eigenvectors and kinetic-energy participation.
    threads
        Threads that share the eigenvalue computations of an undamped batch without
        vectors (the result does not depend on them).

    Returns
    -------
    ModesBatch
    """
    tol = validate_tolerance(tolerance)
    m = mass_diagonal(params)
    v: np.ndarray | None
    if params.damped:
        s, v = _damped_roots(params, stiffness, vectors)
        omega, a = s.imag, s.real
    else:
        A = np.asarray(stiffness, dtype=float) / m[None, :, None]
        if vectors:
            lam, v = np.linalg.eig(A)
        else:
            lam = np.concatenate(run_split(lambda a, b: np.linalg.eigvals(A[a:b]), A.shape[0], threads))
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
    sorted_vectors = None
    if v is not None:
        energy = m[None, :, None] * np.abs(v) ** 2  # (n, dof, mode)
        share = energy / energy.sum(axis=1, keepdims=True)
        participation = np.take_along_axis(share.transpose(0, 2, 1), order[..., None], axis=1)
        sorted_vectors = np.take_along_axis(v, order[:, None, :], axis=2)
    return ModesBatch(
        frequency_hz=omega / (2 * np.pi),
        growth_rate_per_s=a + 0.0,  # + 0.0: no negative zero in any output
        damping_ratio=damping + 0.0,
        unstable=a > tol * modulus,
        participation=participation,
        vectors=sorted_vectors,
    )
