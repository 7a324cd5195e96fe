"""A deliberately plain reference implementation of the model, straight from the spec.

Written independently of ``squeal_model``'s algorithms (it only reads parameter
values from a :class:`~squeal_model.ModelParams`): full 2-D spring arrays
``k_ij = E_ij dx dz / t`` (no column reduction), the stiffness matrix summed
spring by spring from each spring's generalised force, the active set found by
brute force over every run of columns, ``scipy.linalg.eig(K, M)`` for the modes
and a Python loop over samples. Slow on purpose; it is the yardstick of the tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from squeal_model import ModelParams

__all__ = [
    "RefAnalysis",
    "RefEquilibrium",
    "RefModes",
    "RefNoContact",
    "analyse",
    "analyse_samples",
    "candidate_runs",
    "cell_x",
    "consistent_runs",
    "equilibrium",
    "load_vector",
    "mass_matrix",
    "modes",
    "overlap_matrix",
    "patch_field",
    "residual",
    "root_error_bound",
    "spring_stiffness",
    "stiffness_matrix",
    "stiffness_matrix_loops",
    "supports",
]

TRUNC_VAR = 1.0 - 6.0 * math.exp(-4.5) / math.sqrt(2.0 * math.pi) / math.erf(3.0 / math.sqrt(2.0))


class RefNoContact(Exception):  # noqa: N818 - mirrors the core's NoContactError
    """No non-empty run of columns is consistent."""


def cell_x(p: ModelParams) -> np.ndarray:
    """Column centres relative to G, ``x_j = c - L/2 + (j + 1/2) L / nx``."""
    return np.array([p.pad_offset_m - p.pad_length_m / 2 + (j + 0.5) * p.pad_length_m / p.nx for j in range(p.nx)])


def spring_stiffness(p: ModelParams, E: np.ndarray) -> np.ndarray:
    """Full ``(nz, nx)`` spring stiffnesses ``E_ij dx dz / t``."""
    dx = p.pad_length_m / p.nx
    dz = p.pad_width_m / p.nz
    return np.asarray(E, dtype=float) * dx * dz / p.pad_thickness_m


def supports(p: ModelParams) -> list[tuple[float, float]]:
    """``(stiffness, signed position from G)`` of the two supports."""
    c, d = p.pad_offset_m, p.support_spacing_m
    return [(p.support_stiffness_1_n_per_m, c - d / 2), (p.support_stiffness_2_n_per_m, c + d / 2)]


def _spring_vectors(p: ModelParams, x: float, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Gradient of the compression and generalised force of a unit contact force at ``x``.

    ``delta = g . q`` with ``g = (1, -1, -x)``; a compression force ``F`` pushes the disc
    down (``-F``), the pad up (``+F``) with moment ``x F`` about ``G``, and its friction
    ``mu F`` in ``+x`` at height ``-h`` adds ``mu h F``.
    """
    g = np.array([1.0, -1.0, -x])
    b = np.array([-1.0, 1.0, x + mu * p.friction_arm_m])
    return g, b


def _fixed_part(p: ModelParams) -> np.ndarray:
    K = np.zeros((3, 3))
    K[0, 0] += p.disc_stiffness_n_per_m
    for ks, xs in supports(p):
        c = np.array([0.0, 1.0, xs])  # support spring elongation direction
        K += ks * np.outer(c, c)
    return K


def stiffness_matrix(p: ModelParams, k: np.ndarray, active: np.ndarray, mu: float) -> np.ndarray:
    """``K(A, mu)``: minus the Jacobian of the generalised forces, summed over every spring.

    Every spring ``(i, j)`` of the full 2-D array contributes ``-k_ij b_j g_j^T``.
    """
    x = cell_x(p)
    nx = k.shape[1]
    blocks = np.empty((nx, 3, 3))
    for j in range(nx):
        g, b = _spring_vectors(p, x[j], mu)
        blocks[j] = -np.outer(b, g)
    weights = np.where(np.asarray(active, dtype=bool)[None, :], k, 0.0)  # (nz, nx), one weight per spring
    return _fixed_part(p) + np.einsum("ij,jab->ab", weights, blocks)


def stiffness_matrix_loops(p: ModelParams, k: np.ndarray, active: np.ndarray, mu: float) -> np.ndarray:
    """The same as :func:`stiffness_matrix` with an explicit Python loop over springs (slow)."""
    x = cell_x(p)
    K = _fixed_part(p)
    nz, nx = k.shape
    for j in range(nx):
        if not active[j]:
            continue
        g, b = _spring_vectors(p, x[j], mu)
        for i in range(nz):
            K += k[i, j] * -np.outer(b, g)
    return K


def load_vector(p: ModelParams) -> np.ndarray:
    """Generalised force of the pushed supports at ``q = 0``."""
    f = np.zeros(3)
    for ks, xs in supports(p):
        f -= ks * p.support_displacement_m * np.array([0.0, 1.0, xs])
    return f


def residual(p: ModelParams, E: np.ndarray, mu: float, q: np.ndarray) -> np.ndarray:
    """Disc force, pad force and pad moment balances with the unilateral spring law."""
    k = spring_stiffness(p, E)
    x = cell_x(p)
    yd, yp, phi = q
    r = np.array([-p.disc_stiffness_n_per_m * yd, 0.0, 0.0])
    for ks, xs in supports(p):
        force = -ks * (yp + xs * phi + p.support_displacement_m)
        r[1] += force
        r[2] += xs * force
    nz, nx = k.shape
    for j in range(nx):
        delta = yd - yp - x[j] * phi
        if delta <= 0:
            continue
        for i in range(nz):
            force = k[i, j] * delta
            r[0] -= force
            r[1] += force
            r[2] += (x[j] + mu * p.friction_arm_m) * force
    return r


def candidate_runs(nx: int) -> list[tuple[int, int]]:
    """Every run ``[start, stop)`` from the leading edge, from the trailing edge, and all columns."""
    runs = [(0, m) for m in range(1, nx)]
    runs += [(nx - m, nx) for m in range(1, nx)]
    runs.append((0, nx))
    return runs


@dataclass(frozen=True)
class RefEquilibrium:
    """Reference static equilibrium."""

    q: np.ndarray
    start: int
    stop: int
    stiffness: np.ndarray
    compression: np.ndarray
    normal_force: float
    pressure: np.ndarray
    n_consistent: int


def consistent_runs(p: ModelParams, E: np.ndarray, mu: float) -> list[tuple[tuple[int, int], np.ndarray, np.ndarray]]:
    """All runs whose solution compresses exactly their columns: ``[(run, q, K), ...]``."""
    k = spring_stiffness(p, E)
    x = cell_x(p)
    f = load_vector(p)
    out = []
    cols = np.arange(p.nx)
    for start, stop in candidate_runs(p.nx):
        active = (cols >= start) & (cols < stop)
        K = stiffness_matrix(p, k, active, mu)
        try:
            q = scipy.linalg.solve(K, f)
        except scipy.linalg.LinAlgError:
            continue
        delta = q[0] - q[1] - x * q[2]
        if np.array_equal(delta > 0, active):
            out.append(((start, stop), q, K))
    return out


def equilibrium(p: ModelParams, E: np.ndarray, mu: float) -> RefEquilibrium:
    """Brute-force equilibrium; raises :class:`RefNoContact` when no run is consistent."""
    found = consistent_runs(p, E, mu)
    if not found:
        raise RefNoContact(f"no consistent run at mu = {mu}")
    (start, stop), q, K = found[0]
    x = cell_x(p)
    delta = q[0] - q[1] - x * q[2]
    k = spring_stiffness(p, E)
    closed = delta > 0
    normal = 0.0
    for i in range(p.nz):
        for j in range(p.nx):
            if closed[j]:
                normal += k[i, j] * delta[j]
    pressure = np.asarray(E, dtype=float) * np.where(closed, delta, 0.0)[None, :] / p.pad_thickness_m
    return RefEquilibrium(
        q=q,
        start=start,
        stop=stop,
        stiffness=K,
        compression=delta,
        normal_force=normal,
        pressure=pressure,
        n_consistent=len(found),
    )


@dataclass(frozen=True)
class RefModes:
    """Reference modes, sorted by frequency then growth rate."""

    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray
    damping_ratio: np.ndarray
    unstable: np.ndarray
    participation: np.ndarray  # (mode, dof)
    eigenvalues: np.ndarray
    condition: float  # condition number of the unit eigenvector matrix (large next to a coalescence)


def mass_matrix(p: ModelParams) -> np.ndarray:
    """``M = diag(M_d, M_p, J)``."""
    return np.diag([p.disc_mass_kg, p.pad_mass_kg, p.pad_inertia_kg_m2])


def modes(p: ModelParams, K: np.ndarray, tolerance: float = 1e-6) -> RefModes:
    """Modes of ``K v = lambda M v`` by ``scipy.linalg.eig``, ``s^2 = -lambda``."""
    M = mass_matrix(p)
    lam, v = scipy.linalg.eig(K, M)
    rows = []
    for kk in range(3):
        r = np.sqrt(complex(-lam[kk]))
        # the two roots are +r and -r; take the one with omega > 0, or a >= 0 if omega == 0
        candidates = [r, -r]
        pos = [s for s in candidates if s.imag > 0]
        s = pos[0] if pos else max(candidates, key=lambda z: z.real)
        vk = v[:, kk]
        energy = np.array([M[d, d] * abs(vk[d]) ** 2 for d in range(3)])
        rows.append((s.imag, s.real, s, energy / energy.sum(), lam[kk]))
    rows.sort(key=lambda row: (row[0], row[1]))
    omega = np.array([r[0] for r in rows])
    a = np.array([r[1] for r in rows])
    mod = np.array([abs(r[2]) for r in rows])
    return RefModes(
        frequency_hz=omega / (2 * math.pi),
        growth_rate_per_s=a,
        damping_ratio=np.array([-a[i] / mod[i] if mod[i] > 0 else 0.0 for i in range(3)]),
        unstable=np.array([a[i] > tolerance * mod[i] for i in range(3)]),
        participation=np.array([r[3] for r in rows]),
        eigenvalues=np.array([r[4] for r in rows]),
        condition=float(np.linalg.cond(v / np.linalg.norm(v, axis=0))),
    )


@dataclass(frozen=True)
class RefAnalysis:
    """Reference equilibrium and modes of one sample."""

    equilibrium: RefEquilibrium
    modes: RefModes

    @property
    def unstable(self) -> bool:
        """Whether any mode is unstable."""
        return bool(self.modes.unstable.any())


def analyse(p: ModelParams, E: np.ndarray, mu: float, tolerance: float = 1e-6) -> RefAnalysis:
    """Equilibrium and modes of one field."""
    eq = equilibrium(p, E, mu)
    return RefAnalysis(equilibrium=eq, modes=modes(p, eq.stiffness, tolerance))


def analyse_samples(p: ModelParams, fields: np.ndarray, mu: float, tolerance: float = 1e-6) -> list[RefAnalysis]:
    """A plain Python loop over samples."""
    return [analyse(p, E, mu, tolerance) for E in fields]


# -- random patch fields, brute force ---------------------------------------------------------


def overlap_matrix(length: float, n_cells: int, patch: float) -> np.ndarray:
    """``(n_cells, n_patches)`` overlap lengths of square patches tiling ``[0, length]`` from 0."""
    n_patches = 1
    while n_patches * patch < length * (1 - 1e-12):
        n_patches += 1
    cell = length / n_cells
    out = np.zeros((n_cells, n_patches))
    for j in range(n_cells):
        a, b = j * cell, (j + 1) * cell
        for q in range(n_patches):
            lo, hi = q * patch, min((q + 1) * patch, length)
            out[j, q] = max(0.0, min(b, hi) - max(a, lo))
    return out


def patch_field(p: ModelParams, patch: float, values: np.ndarray) -> np.ndarray:
    """Cell moduli ``(nz, nx)``: area-weighted mean of patch moduli ``values[q_z, q_x]``.

    Loops over every cell and every patch that overlaps it.
    """
    ox = overlap_matrix(p.pad_length_m, p.nx, patch)
    oz = overlap_matrix(p.pad_width_m, p.nz, patch)
    dx, dz = p.pad_length_m / p.nx, p.pad_width_m / p.nz
    E = np.zeros((p.nz, p.nx))
    for i in range(p.nz):
        qz = np.flatnonzero(oz[i])
        for j in range(p.nx):
            qx = np.flatnonzero(ox[j])
            total = 0.0
            for a in qz:
                for b in qx:
                    total += oz[i, a] * ox[j, b] * values[a, b]
            E[i, j] = total / (dx * dz)
    return E


# -- comparison helpers -------------------------------------------------------------------------


def canonical_order(frequency: np.ndarray, growth: np.ndarray, rtol: float = 1e-7) -> np.ndarray:
    """Order of modes by frequency, modes of (numerically) equal frequency by growth rate.

    A locked pair shares one frequency up to round-off; this order does not depend
    on which of the two round-off happens to put first.
    """
    order = list(np.argsort(frequency, kind="stable"))
    scale = max(float(np.max(np.abs(frequency))), 1e-300)
    out: list[int] = []
    i = 0
    while i < len(order):
        j = i + 1
        while j < len(order) and frequency[order[j]] - frequency[order[j - 1]] <= rtol * scale:
            j += 1
        out += sorted(order[i:j], key=lambda m: growth[m])
        i = j
    return np.array(out)


#: Backward-error factor of LAPACK's QR (``eig``) and QZ (``ggev``) algorithms: the computed eigenvalues
#: are exact for a matrix (pencil) perturbed by at most about ``n^2 eps`` times its norm, ``n = 3``
#: (Golub & Van Loan, Matrix Computations, sections 7.5.6 and 7.7.5: "a small multiple of u").
BACKWARD_ERROR_FACTOR = 9.0


def root_error_bound(p: ModelParams, K_core: np.ndarray, K_ref: np.ndarray) -> np.ndarray:
    """First-order bound on ``|s_core - s_ref|`` (rad/s) of each mode, in the order of ``modes(p, K_ref)``.

    The reference solves the pencil ``(K, M)`` by QZ, the core ``M^-1 K`` by QR. A backward-stable
    solver returns the eigenvalues of a matrix perturbed by ``E``; to first order eigenvalue ``k``
    then moves by ``|y^H E x| / |y^H M x|`` (right and left eigenvectors ``x``, ``y``), so

    - reference: ``|d lambda| <= c eps (||K|| + |lambda| ||M||) ||y|| ||x|| / |y^H M x|``,
    - core: ``|d lambda| <= c eps ||M^-1 K|| ||M y|| ||x|| / |y^H M x|`` (``M y`` is the left
      eigenvector of ``M^-1 K``), plus the difference of the two assembled matrices,
      ``||K_core - K_ref|| ||y|| ||x|| / |y^H M x|``,

    with ``c = BACKWARD_ERROR_FACTOR``; ``s^2 = -lambda`` gives ``|d s| = |d lambda| / (2 |s|)``.
    The bound grows with the spread of the eigenvalues (``||K|| / |lambda|``) and with their
    conditioning (``||y|| ||x|| / |y^H M x|``, large next to a coalescence); it is not a constant.
    """
    M = mass_matrix(p)
    lam, left, right = scipy.linalg.eig(K_ref, M, left=True, right=True)
    eps = float(np.finfo(float).eps)
    norm_k, norm_m = np.linalg.norm(K_ref, 2), np.linalg.norm(M, 2)
    norm_a = np.linalg.norm(np.linalg.solve(M, K_ref), 2)
    norm_dk = np.linalg.norm(np.asarray(K_core) - K_ref, 2)
    bound = np.empty(3)
    for k in range(3):
        y, x = left[:, k], right[:, k]
        denominator = abs(np.vdot(y, M @ x))
        pencil = np.linalg.norm(y) * np.linalg.norm(x) / denominator
        standard = np.linalg.norm(M @ y) * np.linalg.norm(x) / denominator
        dlam = BACKWARD_ERROR_FACTOR * eps * ((norm_k + abs(lam[k]) * norm_m) * pencil + norm_a * standard)
        dlam += norm_dk * pencil
        bound[k] = dlam / (2 * abs(np.sqrt(complex(-lam[k]))))
    ordered = modes(p, K_ref).eigenvalues
    return np.array([bound[np.argmin(np.abs(lam - value))] for value in ordered])


def assert_modes_match(
    frequency: np.ndarray,
    growth: np.ndarray,
    ref: RefModes,
    *,
    participation: np.ndarray | None = None,
    damping: np.ndarray | None = None,
    unstable: np.ndarray | None = None,
    rtol: float = 1e-9,
    ptol: float | None = None,
    root_tolerance: np.ndarray | None = None,
) -> None:
    """Assert that one sample's modes (core arrays, shape ``(3,)``) match the reference.

    ``ptol`` is the absolute tolerance of the participations (default ``rtol``).
    ``root_tolerance`` (rad/s, one per mode in the order of ``ref``, e.g. from
    :func:`root_error_bound`) replaces ``rtol`` for frequencies and growth rates.
    """
    mine = canonical_order(np.asarray(frequency), np.asarray(growth))
    theirs = canonical_order(ref.frequency_hz, ref.growth_rate_per_s)
    f, a = np.asarray(frequency)[mine], np.asarray(growth)[mine]
    rf, ra = ref.frequency_hz[theirs], ref.growth_rate_per_s[theirs]
    modulus = np.hypot(2 * math.pi * rf, ra)
    if root_tolerance is None:
        np.testing.assert_allclose(f, rf, rtol=rtol, atol=rtol * float(rf.max()), err_msg="frequency")
        np.testing.assert_allclose(a, ra, rtol=0, atol=rtol * float(modulus.max()), err_msg="growth rate")
    else:
        tol = np.asarray(root_tolerance)[theirs]
        np.testing.assert_array_less(np.abs(f - rf), tol / (2 * math.pi), err_msg="frequency (Hz) vs its bound")
        np.testing.assert_array_less(np.abs(a - ra), tol, err_msg="growth rate (1/s) vs its bound")
    if damping is not None:
        np.testing.assert_allclose(np.asarray(damping)[mine], ref.damping_ratio[theirs], rtol=0, atol=rtol)
    if unstable is not None:
        np.testing.assert_array_equal(np.asarray(unstable)[mine], ref.unstable[theirs])
    if participation is not None:
        np.testing.assert_allclose(
            np.asarray(participation)[mine], ref.participation[theirs], rtol=0, atol=rtol if ptol is None else ptol
        )
