"""Static equilibrium with unilateral contact and sliding friction (spec section 3).

The contact springs are reduced to column stiffnesses ``k_j`` (the pad is rigid
and does not roll about ``x``). Because the compression ``delta_j = y_d - y_p -
x_j phi`` is linear in ``x_j``, the consistent active set is a run of columns
from the leading edge, from the trailing edge, or all of them. It is found
exactly by an active-set iteration (solve with a set, take the set where the
solution compresses the springs, repeat), vectorised over a batch of samples;
samples for which the iteration does not settle are solved by enumerating every
run, so the result never depends on a penalty or a tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import FieldShapeError, NoContactError, SingularSystemError
from .params import ModelParams

__all__ = [
    "EquilibriumBatch",
    "assemble_stiffness",
    "load_vector",
    "solve_equilibrium_batch",
]

_MAX_ITERATIONS = 60
_SINGULAR_RCOND = 1e-13


@dataclass(frozen=True, slots=True)
class EquilibriumBatch:
    """Static equilibria of a batch of samples.

    Attributes
    ----------
    q
        ``(n, 3)`` displacements ``(y_d, y_p, phi)`` in m, m, rad.
    start, stop
        ``(n,)`` active columns are ``start <= j < stop``.
    stiffness
        ``(n, 3, 3)`` stiffness matrices ``K(A, mu)`` (N/m, N, N m).
    normal_force_n
        ``(n,)`` total contact force ``N = sum_A k_j delta_j`` (N).
    mu
        ``(n,)`` friction coefficients.
    """

    q: np.ndarray
    start: np.ndarray
    stop: np.ndarray
    stiffness: np.ndarray
    normal_force_n: np.ndarray
    mu: np.ndarray

    @property
    def active_columns(self) -> np.ndarray:
        """``(n,)`` number of columns in the active run (springless columns included, see contact_columns)."""
        count: np.ndarray = self.stop - self.start
        return count

    def contact_columns(self, params: ModelParams) -> np.ndarray:
        """``(n,)`` number of columns in contact that carry springs (spec section 12)."""
        if not params.has_removed_columns:
            return self.active_columns
        counts = np.concatenate([[0], np.cumsum(params.spring_columns)])
        contact: np.ndarray = counts[self.stop] - counts[self.start]
        return contact


def _support_terms(params: ModelParams) -> tuple[float, float, float]:
    k1, k2 = params.support_stiffness_1_n_per_m, params.support_stiffness_2_n_per_m
    x1, x2 = params.support_arms_m
    return k1 + k2, k2 * x2 - k1 * x1, k1 * x1**2 + k2 * x2**2


def load_vector(params: ModelParams) -> np.ndarray:
    """Load vector ``f = (0, -Ks u, -Ksx u)`` of spec section 3, shape ``(3,)`` (N, N, N m)."""
    ks, ksx, _ = _support_terms(params)
    u = params.support_displacement_m
    return np.array([0.0, -ks * u, -ksx * u])


def assemble_stiffness(
    params: ModelParams,
    s0: np.ndarray,
    s1: np.ndarray,
    s2: np.ndarray,
    mu: np.ndarray,
) -> np.ndarray:
    """Stiffness matrices ``K(A, mu)`` of spec section 3.

    Parameters
    ----------
    params
        Model parameters.
    s0, s1, s2
        ``(n,)`` active-set sums ``sum k_j``, ``sum k_j x_j``, ``sum k_j x_j^2``.
    mu
        ``(n,)`` friction coefficients.

    Returns
    -------
    numpy.ndarray
        ``(n, 3, 3)``; rows: disc force, pad force, pad moment about ``G``.
    """
    ks, ksx, ksxx = _support_terms(params)
    muh = np.asarray(mu, dtype=float) * params.friction_arm_m
    n = np.shape(s0)[0]
    K = np.empty((n, 3, 3))
    K[:, 0, 0] = params.disc_stiffness_n_per_m + s0
    K[:, 0, 1] = -s0
    K[:, 0, 2] = -s1
    K[:, 1, 0] = -s0
    K[:, 1, 1] = ks + s0
    K[:, 1, 2] = ksx + s1
    K[:, 2, 0] = -(s1 + muh * s0)
    K[:, 2, 1] = ksx + s1 + muh * s0
    K[:, 2, 2] = ksxx + s2 + muh * s1
    return K


def _det3(K: np.ndarray) -> np.ndarray:
    """Determinants of ``(n, 3, 3)`` matrices, relative to the product of their row norms."""
    a, b, c = K[:, 0], K[:, 1], K[:, 2]
    det = (
        a[:, 0] * (b[:, 1] * c[:, 2] - b[:, 2] * c[:, 1])
        - a[:, 1] * (b[:, 0] * c[:, 2] - b[:, 2] * c[:, 0])
        + a[:, 2] * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    )
    rows = np.einsum("nij,nij->ni", K, K)  # squared row norms
    norms = np.sqrt(rows[:, 0] * rows[:, 1] * rows[:, 2])
    relative: np.ndarray = det / np.where(norms > 0, norms, 1.0)
    return relative


def _solve(K: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``K q = f`` for each sample; return ``q`` and a mask of singular systems."""
    singular = ~(np.abs(_det3(K)) > _SINGULAR_RCOND)
    if singular.any():
        K = K.copy()
        K[singular] = np.eye(3)
    q = np.linalg.solve(K, np.broadcast_to(f, (K.shape[0], 3))[..., None])[..., 0]
    q[singular] = np.nan
    return q, singular


def _active_runs(q: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Columns where ``delta = y_d - y_p - x phi > 0``, as runs ``[start, stop)``."""
    nx = x.size
    a = q[:, 0] - q[:, 1]
    phi = q[:, 2]
    start = np.zeros(q.shape[0], dtype=np.int64)
    stop = np.full(q.shape[0], nx, dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        threshold = a / phi
    pos, neg, flat = phi > 0, phi < 0, phi == 0
    # phi > 0: delta > 0 where x < a/phi (a run from the leading edge)
    stop[pos] = np.searchsorted(x, threshold[pos], side="left")
    # phi < 0: delta > 0 where x > a/phi (a run from the trailing edge)
    start[neg] = np.searchsorted(x, threshold[neg], side="right")
    stop[flat & ~(a > 0)] = 0
    bad = ~np.isfinite(q).all(axis=1)
    start[bad] = 0
    stop[bad] = 0
    return start, stop


def _run_sums(
    k: np.ndarray, X: np.ndarray, start: np.ndarray, stop: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(S0, S1, S2)`` over the runs ``start <= j < stop`` of each row of ``k``."""
    sums = _RunSums(k, X[:, 1])
    S = sums.between(np.arange(k.shape[0]), start, stop)
    return S[:, 0], S[:, 1], S[:, 2]


#: Columns per block of :class:`_RunSums` (a power of two: blocks are summed as a tree).
_BLOCK = 16
#: Numbers in each buffer of a run-sum pass (small enough to be reused from the heap, not freshly mapped).
_SLAB_NUMBERS = 8192


def _tree_sum(a: np.ndarray) -> np.ndarray:
    """Sum over the first axis (of length :data:`_BLOCK`) by halving: a fixed order of additions."""
    while a.shape[0] > 1:
        half = a.shape[0] // 2
        a = a[:half] + a[half:]
    out: np.ndarray = a[0]
    return out


class _RunSums:
    """Sums ``S_r = sum_(start <= j < stop) k_j x_j^r`` (``r = 0, 1, 2``) of many runs of each sample.

    The prefix sum of a run ``[0, stop)`` is the cumulated sum of the whole blocks of
    :data:`_BLOCK` columns before ``stop`` plus the sum of the rest of its block, in an
    order of additions fixed per sample: a sample's sums are the same whatever the batch
    it is computed in, and a run costs ``O(_BLOCK)`` instead of ``O(nx)`` once the blocks
    are summed (one pass over the columns per batch instead of one per active-set
    iteration). The columns are read as ``(column, sample)`` rows, block by block, so that
    no temporary array is larger than one block.
    """

    __slots__ = ("_kt", "_nb", "_powers", "_prefix")

    def __init__(self, k: np.ndarray, x: np.ndarray) -> None:
        n, nx = k.shape
        nb = -(-nx // _BLOCK)
        kt = np.ascontiguousarray(k.T)  # no copy when k is column-major (as the field samplers give it)
        padded = np.zeros(nb * _BLOCK)
        padded[:nx] = x
        self._kt = kt
        self._nb = nb
        self._powers = (np.ones_like(padded), padded, padded * padded)
        self._prefix = np.zeros((3, nb + 1, n))
        self._fill()

    def _fill(self) -> None:
        """The block prefix sums of every sample."""
        kt, nb, powers, block_sums = self._kt, self._nb, self._powers, self._prefix
        nx, n = kt.shape
        full = nx // _BLOCK  # whole blocks, a few at a time ...
        half = _BLOCK // 2
        step = max(1, _SLAB_NUMBERS // (half * max(n, 1)))
        # two small buffers (reused from block to block: no fresh memory to fault in) for the first
        # halving, with the products x_j^r formed in them: the same additions as halving the products
        level_buf, other_buf = np.empty((step, half, n)), np.empty((step, half, n))
        for j0 in range(0, full, step):
            j1 = min(full, j0 + step)
            whole = kt[j0 * _BLOCK : j1 * _BLOCK].reshape(j1 - j0, _BLOCK, n)
            level, other = level_buf[: j1 - j0], other_buf[: j1 - j0]
            for r in range(3):
                if r == 0:
                    np.add(whole[:, :half], whole[:, half:], out=level)
                else:
                    w = powers[r][j0 * _BLOCK : j1 * _BLOCK].reshape(j1 - j0, _BLOCK, 1)
                    np.multiply(whole[:, :half], w[:, :half], out=level)
                    np.multiply(whole[:, half:], w[:, half:], out=other)
                    np.add(level, other, out=level)
                width = half
                while width > 1:  # the rest of the halving, in place
                    width //= 2
                    np.add(level[:, :width], level[:, width : 2 * width], out=level[:, :width])
                for j in range(j0, j1):  # cumulated block by block (a cumsum's additions without its strided loop)
                    block_sums[r, j + 1] = block_sums[r, j] + level[j - j0, 0]
        if full < nb:  # ... and the last one, padded with columns without stiffness
            j0 = full * _BLOCK
            rows = np.concatenate([kt[j0:], np.zeros((_BLOCK - (nx - j0), n))])
            for r in range(3):
                w = rows if r == 0 else rows * powers[r][j0 : j0 + _BLOCK, None]
                block_sums[r, nb] = block_sums[r, full] + _tree_sum(w)

    def upto(self, rows: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """``(m, 3)`` sums over ``0 <= j < stop[i]`` of samples ``rows[i]``."""
        nx = self._kt.shape[0]
        q, rem = np.divmod(stop, _BLOCK)
        inside = np.arange(_BLOCK)[:, None]
        cols = np.minimum(q, self._nb - 1) * _BLOCK + inside  # (_BLOCK, m)
        keep = (inside < rem) & (cols < nx)
        cols = np.minimum(cols, nx - 1)
        k = np.where(keep, self._kt[cols, rows], 0.0)
        out = np.empty((rows.size, 3))
        for r in range(3):
            w = k if r == 0 else k * self._powers[r][cols]
            out[:, r] = self._prefix[r, q, rows] + _tree_sum(w)
        return out

    def between(self, rows: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
        """``(m, 3)`` sums over ``start[i] <= j < stop[i]`` of samples ``rows[i]`` (0 for an empty run)."""
        S = self.upto(rows, stop)
        tail = start > 0
        if tail.any():
            S[tail] -= self.upto(rows[tail], start[tail])
        S[stop <= start] = 0.0
        return S


def _consistent(q: np.ndarray, x: np.ndarray, start: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """Whether ``delta > 0`` exactly on ``start <= j < stop`` (a non-empty run).

    ``delta_j = y_d - y_p - x_j phi`` is monotone in ``j`` also in floating point
    (rounding is monotone), so the signs at the run's ends and just outside decide.
    """
    nx = x.size
    nonempty = stop > start
    first = np.clip(start, 0, nx - 1)
    last = np.clip(stop - 1, 0, nx - 1)
    before = np.clip(start - 1, 0, nx - 1)
    after = np.clip(stop, 0, nx - 1)

    def delta(j: np.ndarray) -> np.ndarray:
        compression: np.ndarray = q[:, 0] - q[:, 1] - x[j] * q[:, 2]
        return compression

    ok = nonempty & (delta(first) > 0) & (delta(last) > 0)
    ok &= (start == 0) | ~(delta(before) > 0)
    ok &= (stop == nx) | ~(delta(after) > 0)
    consistent: np.ndarray = ok & np.isfinite(q).all(axis=1)
    return consistent


def _enumerate_runs(
    params: ModelParams, k: np.ndarray, x: np.ndarray, mu: float, f: np.ndarray
) -> tuple[int, int] | None:
    """Find the consistent run of one sample by trying every run; ``None`` if there is none."""
    nx = x.size
    m = np.arange(1, nx + 1)
    starts = np.concatenate([np.zeros(nx, dtype=np.int64), nx - m[:-1]])
    stops = np.concatenate([m, np.full(nx - 1, nx, dtype=np.int64)])
    p0 = np.concatenate([[0.0], np.cumsum(k)])
    p1 = np.concatenate([[0.0], np.cumsum(k * x)])
    p2 = np.concatenate([[0.0], np.cumsum(k * x * x)])
    s0, s1, s2 = (p[stops] - p[starts] for p in (p0, p1, p2))
    K = assemble_stiffness(params, s0, s1, s2, np.full(s0.shape, mu))
    q, singular = _solve(K, f)
    delta = q[:, :1] - q[:, 1:2] - x[None, :] * q[:, 2:3]
    cols = np.arange(nx)
    active = (cols[None, :] >= starts[:, None]) & (cols[None, :] < stops[:, None])
    consistent = ((delta > 0) == active).all(axis=1) & ~singular
    hits = np.flatnonzero(consistent)
    if hits.size == 0:
        return None
    return int(starts[hits[0]]), int(stops[hits[0]])


def _mean_field_run(
    params: ModelParams, k_mean: np.ndarray, x: np.ndarray, mu: float, f: np.ndarray
) -> tuple[int, int]:
    """The run of the mean field by the active-set iteration, in scalars: the samples' starting guess.

    The iteration stops at a consistent run, or keeps the last non-empty one. The samples'
    results do not depend on the guess: each is iterated to its own consistent run and
    checked exactly.
    """
    nx = x.size
    p0 = np.concatenate([[0.0], np.cumsum(k_mean)]).tolist()
    p1 = np.concatenate([[0.0], np.cumsum(k_mean * x)]).tolist()
    p2 = np.concatenate([[0.0], np.cumsum(k_mean * x * x)]).tolist()
    ks, ksx, ksxx = _support_terms(params)
    muh = mu * params.friction_arm_m
    kd = params.disc_stiffness_n_per_m
    run = (0, nx)
    for _ in range(_MAX_ITERATIONS):
        a, b = run
        s0, s1, s2 = p0[b] - p0[a], p1[b] - p1[a], p2[b] - p2[a]
        K = np.array(
            [
                [kd + s0, -s0, -s1],
                [-s0, ks + s0, ksx + s1],
                [-(s1 + muh * s0), ksx + s1 + muh * s0, ksxx + s2 + muh * s1],
            ]
        )
        if not abs(float(_det3(K[None])[0])) > _SINGULAR_RCOND:
            return run
        q = np.linalg.solve(K, f)
        if not np.isfinite(q).all():
            return run
        gap, phi = float(q[0] - q[1]), float(q[2])
        if phi > 0:
            new = (0, int(np.searchsorted(x, gap / phi, side="left")))
        elif phi < 0:
            new = (int(np.searchsorted(x, gap / phi, side="right")), nx)
        else:
            new = (0, nx) if gap > 0 else (0, 0)
        if new[1] <= new[0] or new == run:
            return run
        run = new
    return run


def _which(i: int, n: int) -> str:
    """``"sample i: "`` in the message of a batch of several samples, nothing for a single one."""
    return f"sample {i}: " if n > 1 else ""


def solve_equilibrium_batch(
    params: ModelParams,
    column_stiffness: np.ndarray,
    mu: float | np.ndarray,
) -> EquilibriumBatch:
    """Static equilibria of a batch of samples with unilateral contact (spec section 3).

    Parameters
    ----------
    params
        Model parameters.
    column_stiffness
        ``(n, nx)`` column stiffnesses ``k_j = sum_i k_ij`` (N/m), ``j = 0`` at the leading edge.
    mu
        Friction coefficient, scalar or ``(n,)``.

    Returns
    -------
    EquilibriumBatch

    Raises
    ------
    NoContactError
        For a sample without any consistent contact (the pad lifts off completely).
    SingularSystemError
        For a sample whose stiffness matrix is singular.

    Notes
    -----
    ``K(A, mu) q = f`` with ``K``, ``f`` of spec section 3; the active set ``A`` is
    consistent: ``delta_j > 0`` exactly on ``A``.
    """
    k = np.atleast_2d(np.asarray(column_stiffness, dtype=float))
    n, nx = k.shape
    if nx != params.nx:
        raise FieldShapeError(f"column_stiffness has {nx} columns, params.nx is {params.nx}")
    mu_arr = np.broadcast_to(np.asarray(mu, dtype=float), (n,)).copy()
    if params.has_removed_columns:  # chamfers and slots (spec section 12): no springs there
        k = k * params.spring_columns
    x = params.column_x_m
    X = np.stack([np.ones_like(x), x, x * x], axis=1)
    f = load_vector(params)
    # Start every sample from the run of the mean field: most samples then settle at once.
    start = np.zeros(n, dtype=np.int64)
    stop = np.full(n, nx, dtype=np.int64)
    start[:], stop[:] = _mean_field_run(params, k.mean(axis=0), x, float(mu_arr[0]), f)

    q = np.empty((n, 3))
    K_out = np.empty((n, 3, 3))
    S_out = np.empty((n, 2))
    singular = np.zeros(n, dtype=bool)  # of each sample's last solve (the matrix in K_out)
    pending = np.arange(n)
    sums = _RunSums(k, x)
    for _ in range(_MAX_ITERATIONS):
        S = sums.between(pending, start[pending], stop[pending])
        s0, s1, s2 = S[:, 0], S[:, 1], S[:, 2]
        K = assemble_stiffness(params, s0, s1, s2, mu_arr[pending])
        qp, singular[pending] = _solve(K, f)
        q[pending], K_out[pending] = qp, K
        S_out[pending, 0], S_out[pending, 1] = s0, s1
        new_start, new_stop = _active_runs(qp, x)
        moved = (new_start != start[pending]) | (new_stop != stop[pending])
        start[pending] = new_start
        stop[pending] = new_stop
        pending = pending[moved]
        if pending.size == 0:
            break

    # Exact check of every sample; enumerate the runs of any sample that did not settle.
    unsettled = np.zeros(n, dtype=bool)
    unsettled[pending] = True
    ok = ~unsettled & _consistent(q, x, start, stop)
    for i in np.flatnonzero(~ok):
        run = _enumerate_runs(params, k[i], x, float(mu_arr[i]), f)
        if run is None:
            everything = (np.zeros(1, dtype=np.int64), np.full(1, nx, dtype=np.int64))
            K_all = assemble_stiffness(params, *_run_sums(k[i : i + 1], X, *everything), mu_arr[i : i + 1])
            if _solve(K_all, f)[1][0]:
                raise SingularSystemError(
                    f"{_which(int(i), n)}the static stiffness matrix is singular at mu = {mu_arr[i]:g}; "
                    "check the support stiffnesses and the disc stiffness"
                )
            raise NoContactError(
                f"{_which(int(i), n)}no consistent contact at mu = {mu_arr[i]:g} "
                f"(support displacement {params.support_displacement_m:g} m): the pad lifts off the disc "
                "completely; push the supports towards the disc (support_displacement_m > 0) "
                "or lower the friction coefficient"
            )
        start[i], stop[i] = run
        S = sums.between(np.array([i]), start[i : i + 1], stop[i : i + 1])
        s0, s1, s2 = S[:, 0], S[:, 1], S[:, 2]
        K = assemble_stiffness(params, s0, s1, s2, mu_arr[i : i + 1])
        q[i : i + 1], singular[i : i + 1] = _solve(K, f)
        K_out[i], S_out[i] = K[0], (s0[0], s1[0])

    if singular.any():
        bad = int(np.flatnonzero(singular)[0])
        raise SingularSystemError(
            f"{_which(bad, n)}the static stiffness matrix is singular at mu = {mu_arr[bad]:g}; "
            "check the support stiffnesses and the disc stiffness"
        )
    normal = S_out[:, 0] * (q[:, 0] - q[:, 1]) - S_out[:, 1] * q[:, 2]
    return EquilibriumBatch(q=q, start=start, stop=stop, stiffness=K_out, normal_force_n=normal, mu=mu_arr)
