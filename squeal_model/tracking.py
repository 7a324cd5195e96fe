"""Mode tracking through a friction sweep (spec section 14).

Modes sorted by frequency swap identity where branches cross or veer. Between two
neighbouring friction coefficients the modes are matched by the modal assurance
criterion (MAC) of their mass-normalised eigenvectors,

    MAC(a, b) = |a^H M b|^2 / ((a^H M a) (b^H M b)),

with the optimal one-to-one assignment (:func:`scipy.optimize.linear_sum_assignment`).
Where the match is not clear (a branch's MAC below :data:`CONFIDENT_MAC`, or a
competitor within :data:`CONFIDENT_MARGIN`), the interval is halved and matched
again, down to :data:`MIN_TRACKING_STEP` (at most :data:`REFINE_BUDGET` halvings per
interval), so that the branches do not depend on the sweep's step. Two modes locked
or about to lock (relative frequency gap below :data:`CLOSE_PAIR`) have coalescing
eigenvectors that no MAC tells apart: they are matched as a pair, in frequency order.
Each branch is named once, at the first point of the sweep, by the degree of freedom
with the largest kinetic-energy participation (an optimal assignment, so that two
branches never share a name).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from .modes import DOF_NAMES

__all__ = [
    "CLOSE_PAIR",
    "CONFIDENT_MAC",
    "CONFIDENT_MARGIN",
    "MIN_TRACKING_STEP",
    "REFINE_BUDGET",
    "branch_names",
    "mac_matrices",
    "match_modes",
]

#: A match is clear when every branch's MAC reaches this ...
CONFIDENT_MAC = 0.9
#: ... and no other mode of the next point comes within this of it.
CONFIDENT_MARGIN = 0.2
#: Smallest friction interval that is halved to clear up a match.
MIN_TRACKING_STEP = 1e-7
#: Relative frequency gap below which two modes are a (nearly) locked pair.
CLOSE_PAIR = 0.05
_CHUNK = 4096
#: Most extra analyses spent on clearing up one interval of the sweep.
REFINE_BUDGET = 256


def mac_matrices(mass: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` MAC of mode ``i`` of ``a`` with mode ``j`` of ``b``.

    Parameters
    ----------
    mass
        ``(3,)`` diagonal of the mass matrix.
    a, b
        ``(n, dof, mode)`` complex eigenvectors.
    """
    w = np.sqrt(np.asarray(mass, dtype=float))[None, :, None]
    wa, wb = w * a, w * b
    cross = np.abs(np.einsum("ndi,ndj->nij", wa.conj(), wb)) ** 2
    na = np.einsum("ndi,ndi->ni", wa.conj(), wa).real
    nb = np.einsum("ndj,ndj->nj", wb.conj(), wb).real
    mac: np.ndarray = cross / (na[:, :, None] * nb[:, None, :])
    return mac


def _clear(mac: np.ndarray) -> np.ndarray:
    """``(n,)`` whether the identity is the clear match of each ``(3, 3)`` MAC matrix."""
    diag = np.diagonal(mac, axis1=1, axis2=2)
    off = mac.copy()
    idx = np.arange(3)
    off[:, idx, idx] = -np.inf
    rival = np.maximum(off.max(axis=2), off.max(axis=1))
    result: np.ndarray = (diag >= CONFIDENT_MAC).all(axis=1) & ((diag - rival) >= CONFIDENT_MARGIN).all(axis=1)
    return result


def _assign(mac: np.ndarray) -> tuple[np.ndarray, bool]:
    """The optimal match of one ``(3, 3)`` MAC matrix, and whether it is clear."""
    rows, cols = linear_sum_assignment(mac, maximize=True)
    perm = np.empty(3, dtype=int)
    perm[rows] = cols
    permuted = mac[:, perm]
    return perm, bool(_clear(permuted[None])[0])


def _close_pair(frequency_hz: np.ndarray) -> int | None:
    """``k`` when modes ``k`` and ``k + 1`` are locked or about to lock (:data:`CLOSE_PAIR`), else ``None``."""
    gaps = [abs(frequency_hz[k + 1] - frequency_hz[k]) / max(abs(frequency_hz[k + 1]), 1.0) for k in range(2)]
    k = int(np.argmin(gaps))
    return k if gaps[k] <= CLOSE_PAIR else None


def _match(mac: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> tuple[np.ndarray, bool]:
    """The optimal match of one interval and whether it is clear.

    A pair locked or about to lock at both ends (spec section 4: one frequency, growth
    rates ``+a`` and ``-a``; its eigenvectors coalesce, so their MAC cannot tell the two
    apart) is matched as a whole and keeps its frequency order inside.
    """
    ka, kb = _close_pair(fa), _close_pair(fb)
    if ka is not None and ka == kb:
        other = 2 if ka == 0 else 0
        pair = [ka, ka + 1]
        m = np.array(
            [[mac[np.ix_(pair, pair)].max(), mac[pair, other].max()], [mac[other, pair].max(), mac[other, other]]]
        )
        if m[0, 0] + m[1, 1] >= m[0, 1] + m[1, 0]:
            return np.arange(3), bool(min(m[0, 0], m[1, 1]) >= CONFIDENT_MAC)
    return _assign(mac)


def match_modes(
    mass: np.ndarray,
    mu: np.ndarray,
    vectors: np.ndarray,
    frequency_hz: np.ndarray,
    modes_at: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
) -> np.ndarray:
    """``(n - 1, 3)`` match between neighbouring points: mode ``perm[t, i]`` of point ``t + 1`` continues mode ``i``.

    Parameters
    ----------
    mass
        ``(3,)`` diagonal of the mass matrix.
    mu
        ``(n,)`` increasing friction coefficients.
    vectors
        ``(n, 3, 3)`` eigenvectors of the sorted modes at ``mu``.
    frequency_hz
        ``(n, 3)`` their frequencies.
    modes_at
        ``(vectors, frequencies)`` at other friction coefficients ``(k,)``, used to halve
        unclear intervals.
    """
    n = mu.size
    perm = np.tile(np.arange(3), (max(n - 1, 0), 1))
    if n < 2:
        return perm
    roots: dict[int, _Node] = {}
    for c in range(0, n - 1, _CHUNK):  # in chunks: the MAC of all pairs at once would dwarf the sweep
        d = min(n - 1, c + _CHUNK)
        mac = mac_matrices(mass, vectors[c:d], vectors[c + 1 : d + 1])
        for t in (c + np.flatnonzero(~_clear(mac))).tolist():
            a = (float(mu[t]), vectors[t], frequency_hz[t])
            b = (float(mu[t + 1]), vectors[t + 1], frequency_hz[t + 1])
            roots[t] = _Node(a, b, mac[t - c], [REFINE_BUDGET])
    frontier = list(roots.values())
    while frontier:
        # halve every unclear interval of this level with one batch of analyses
        split = [node for node in frontier if node.needs_halving()]
        if not split:
            break
        mids = np.array([0.5 * (node.a[0] + node.b[0]) for node in split])
        vm, fm = modes_at(mids)
        frontier = []
        for node, mid, v, f in zip(split, mids.tolist(), vm, fm, strict=True):
            m = (mid, v, f)
            first = _Node(node.a, m, mac_matrices(mass, node.a[1][None], v[None])[0], node.budget)
            second = _Node(m, node.b, mac_matrices(mass, v[None], node.b[1][None])[0], node.budget)
            node.children = (first, second)
            frontier += [first, second]
    for t, node in roots.items():
        perm[t] = node.resolve()
    return perm


_End = tuple[float, np.ndarray, np.ndarray]


class _Node:
    """One interval of the tracking: its ends, their MAC, and its halves once split."""

    __slots__ = ("a", "b", "budget", "children", "clear", "mac", "perm")

    def __init__(self, a: _End, b: _End, mac: np.ndarray, budget: list[int]) -> None:
        self.a, self.b, self.mac, self.budget = a, b, mac, budget
        self.perm, self.clear = _match(mac, a[2], b[2])
        self.children: tuple[_Node, _Node] | None = None

    def needs_halving(self) -> bool:
        if self.clear or self.b[0] - self.a[0] <= MIN_TRACKING_STEP or self.budget[0] <= 0:
            return False
        self.budget[0] -= 1
        return True

    def resolve(self) -> np.ndarray:
        if self.children is None:
            return self.perm
        first, second = (c.resolve() for c in self.children)
        composed: np.ndarray = second[first]
        return composed


def branch_names(participation: np.ndarray) -> tuple[str, ...]:
    """Names of the modes at the first point: each branch its largest-participation DOF, all distinct.

    ``participation`` is ``(3 modes, 3 dofs)``; the optimal assignment of modes to DOF
    names maximises the summed participation (ties to the largest share first).
    """
    rows, cols = linear_sum_assignment(np.asarray(participation, dtype=float), maximize=True)
    names = [""] * 3
    for r, c in zip(rows, cols, strict=True):
        names[int(r)] = DOF_NAMES[int(c)]
    return tuple(names)
