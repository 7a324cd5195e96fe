"""Mode tracking through a friction sweep (spec section 14).

Modes sorted by frequency swap identity where branches cross or veer. A branch is a continuous
curve of its root ``s = a + j omega`` in the complex plane, carried by a continuously changing
eigenvector. Between two neighbouring friction coefficients the modes are matched by two
measures:

- the modal assurance criterion (MAC) of their mass-normalised eigenvectors,

      MAC(a, b) = |a^H M b|^2 / ((a^H M a) (b^H M b)),

  with the optimal one-to-one assignment (:func:`scipy.optimize.linear_sum_assignment`); it is
  clear when every matched MAC reaches :data:`CONFIDENT_MAC` and no rival comes within
  :data:`CONFIDENT_MARGIN` of it;
- the distance of the roots ``|s_a - s_b|`` (1/s): the assignment of the nearest roots is clear
  when each matched root lies at most :data:`CONTINUITY_RATIO` as far as any rival.

A clear MAC match is taken unless the roots contradict it (a rival root closer than
:data:`CONTRADICTION_RATIO` times the matched one: a veering or a crossing between the two
points); a clear root match is taken where the eigenvectors cannot tell (near a coalescence,
where they become parallel). Any other interval is halved and matched again, down to
:data:`MIN_TRACKING_STEP` and at most :data:`REFINE_BUDGET` halvings per interval of the sweep.
An interval left unclear there (a coalescence of an undamped pair, where roots and eigenvectors
both merge) takes the assignment of the nearest roots, the sorted order where that is a tie, and
is reported as such, so that the sweep can match the branches through an undamped lock-in window
by the MAC across it (:func:`match_across`).

Each branch is named once, at the first point of the sweep, by the degree of freedom with the
largest kinetic-energy participation (an optimal assignment, so that two branches never share a
name).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment

from .modes import DOF_NAMES

__all__ = [
    "CONFIDENT_MAC",
    "CONFIDENT_MARGIN",
    "CONTINUITY_RATIO",
    "CONTRADICTION_RATIO",
    "MIN_TRACKING_STEP",
    "REFINE_BUDGET",
    "branch_names",
    "mac_matrices",
    "match_across",
    "match_modes",
]

#: A MAC match is clear when every branch's MAC reaches this ...
CONFIDENT_MAC = 0.9
#: ... and no other mode comes within this of it (spec section 14).
CONFIDENT_MARGIN = 0.1
#: A match of the nearest roots is clear when each matched root lies at most this fraction of the
#: distance to any rival root.
CONTINUITY_RATIO = 0.25
#: A MAC match is contradicted when a rival root lies closer than this fraction of the matched one.
CONTRADICTION_RATIO = 0.5
#: Smallest friction interval that is halved to clear up a match.
MIN_TRACKING_STEP = 1e-7
#: Most extra analyses spent on clearing up one interval of the sweep.
REFINE_BUDGET = 256
_CHUNK = 4096
_IDENTITY = np.arange(3)

#: Eigenvectors and roots at some friction coefficients: ``(k, 3, 3)`` vectors, ``(k, 3)`` complex roots.
ModesAt = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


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


def _root_distances(sa: np.ndarray, sb: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` ``|s_a[i] - s_b[j]|`` of ``(n, 3)`` roots."""
    dist: np.ndarray = np.abs(sa[:, :, None] - sb[:, None, :])
    return dist


_NEXT, _AFTER = (_IDENTITY + 1) % 3, (_IDENTITY + 2) % 3


def _rival_max(m: np.ndarray) -> np.ndarray:
    """``(n, 3)`` the largest entry of each ``(3, 3)`` matrix off the diagonal, in row ``i`` or column ``i``."""
    row = np.maximum(m[:, _IDENTITY, _NEXT], m[:, _IDENTITY, _AFTER])
    col = np.maximum(m[:, _NEXT, _IDENTITY], m[:, _AFTER, _IDENTITY])
    result: np.ndarray = np.maximum(row, col)
    return result


def _rival_min(m: np.ndarray) -> np.ndarray:
    """``(n, 3)`` the smallest entry of each ``(3, 3)`` matrix off the diagonal, in row ``i`` or column ``i``."""
    row = np.minimum(m[:, _IDENTITY, _NEXT], m[:, _IDENTITY, _AFTER])
    col = np.minimum(m[:, _NEXT, _IDENTITY], m[:, _AFTER, _IDENTITY])
    result: np.ndarray = np.minimum(row, col)
    return result


def _mac_clear(mac: np.ndarray) -> np.ndarray:
    """``(n,)`` whether the identity is the clear MAC match of each ``(3, 3)`` matrix."""
    diag = mac[:, _IDENTITY, _IDENTITY]
    result: np.ndarray = ((diag >= CONFIDENT_MAC) & (diag - _rival_max(mac) >= CONFIDENT_MARGIN)).all(axis=1)
    return result


def _roots_clear(dist: np.ndarray) -> np.ndarray:
    """``(n,)`` whether the identity is the clear match of the nearest roots."""
    near: np.ndarray = dist[:, _IDENTITY, _IDENTITY] <= CONTINUITY_RATIO * _rival_min(dist)
    return np.asarray(near.all(axis=1))


def _contradicted(dist: np.ndarray) -> np.ndarray:
    """``(n,)`` whether a rival root lies much closer than the identity's (a veering or a crossing)."""
    closer: np.ndarray = _rival_min(dist) < CONTRADICTION_RATIO * dist[:, _IDENTITY, _IDENTITY]
    return np.asarray(closer.any(axis=1))


def _fast_clear(mac: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """``(n,)`` intervals where the sorted order is the clear match (the common case, vectorised)."""
    by_mac = _mac_clear(mac)
    result: np.ndarray = np.where(by_mac, ~_contradicted(dist), _roots_clear(dist))
    return result


def _permuted(m: np.ndarray, perm: np.ndarray) -> np.ndarray:
    return m[None][:, :, perm]


def _best(cost: np.ndarray, *, maximize: bool) -> np.ndarray:
    rows, cols = linear_sum_assignment(cost, maximize=maximize)
    perm = np.empty(3, dtype=int)
    perm[rows] = cols
    return perm


def _decide(mac: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, bool]:
    """The match of one interval from its ``(3, 3)`` MAC and root distances, and whether it is clear.

    When it is not clear the match returned is the fallback: the nearest roots (the sorted order
    where its total distance ties with theirs to 1e-9).
    """
    by_mac = _best(mac, maximize=True)
    by_roots = _best(dist, maximize=False)
    d_roots = _permuted(dist, by_roots)
    mac_clear = bool(_mac_clear(_permuted(mac, by_mac))[0])
    roots_clear = bool(_roots_clear(d_roots)[0])
    if mac_clear and not bool(_contradicted(_permuted(dist, by_mac))[0]):
        return by_mac, True
    if roots_clear and not mac_clear:
        return by_roots, True
    if roots_clear:
        return by_roots, False
    total = float(np.trace(d_roots[0]))
    if float(np.trace(dist)) <= total * (1 + 1e-9) + 1e-300:
        return _IDENTITY.copy(), False
    return by_roots, False


_End = tuple[float, np.ndarray, np.ndarray]


class _Node:
    """One interval of the tracking: its ends, its match, and its halves once split."""

    __slots__ = ("a", "b", "budget", "children", "clear", "perm")

    def __init__(self, mass: np.ndarray, a: _End, b: _End, budget: list[int]) -> None:
        self.a, self.b, self.budget = a, b, budget
        mac = mac_matrices(mass, a[1][None], b[1][None])[0]
        dist = _root_distances(a[2][None], b[2][None])[0]
        self.perm, self.clear = _decide(mac, dist)
        self.children: tuple[_Node, _Node] | None = None

    def needs_halving(self) -> bool:
        if self.clear or self.b[0] - self.a[0] <= MIN_TRACKING_STEP or self.budget[0] <= 0:
            return False
        self.budget[0] -= 1
        return True

    def resolve(self) -> tuple[np.ndarray, bool]:
        """The composed match and whether every piece of it was clear."""
        if self.children is None:
            return self.perm, self.clear
        (p1, c1), (p2, c2) = (c.resolve() for c in self.children)
        composed: np.ndarray = p2[p1]
        return composed, c1 and c2


def match_modes(
    mass: np.ndarray,
    mu: np.ndarray,
    vectors: np.ndarray,
    roots: np.ndarray,
    modes_at: ModesAt,
) -> tuple[np.ndarray, np.ndarray]:
    """Match the modes of neighbouring points.

    Parameters
    ----------
    mass
        ``(3,)`` diagonal of the mass matrix.
    mu
        ``(n,)`` increasing friction coefficients.
    vectors
        ``(n, 3, 3)`` eigenvectors of the sorted modes at ``mu``.
    roots
        ``(n, 3)`` their roots ``s = a + j omega`` (1/s).
    modes_at
        ``(vectors, roots)`` at other friction coefficients ``(k,)``, used to halve unclear
        intervals.

    Returns
    -------
    perm
        ``(n - 1, 3)``: mode ``perm[t, i]`` of point ``t + 1`` continues mode ``i`` of point ``t``.
    clear
        ``(n - 1,)`` whether the match of each interval was clear (else it is the fallback of
        the finest halving: a coalescence).
    """
    n = mu.size
    perm = np.tile(_IDENTITY, (max(n - 1, 0), 1))
    clear = np.ones(max(n - 1, 0), dtype=bool)
    if n < 2:
        return perm, clear
    roots_of: dict[int, _Node] = {}
    for c in range(0, n - 1, _CHUNK):  # in chunks: the MAC of all pairs at once would dwarf the sweep
        d = min(n - 1, c + _CHUNK)
        mac = mac_matrices(mass, vectors[c:d], vectors[c + 1 : d + 1])
        dist = _root_distances(roots[c:d], roots[c + 1 : d + 1])
        for t in (c + np.flatnonzero(~_fast_clear(mac, dist))).tolist():
            a = (float(mu[t]), vectors[t], roots[t])
            b = (float(mu[t + 1]), vectors[t + 1], roots[t + 1])
            roots_of[t] = _Node(mass, a, b, [REFINE_BUDGET])
    frontier = list(roots_of.values())
    while frontier:
        # halve every unclear interval of this level with one batch of analyses
        split = [node for node in frontier if node.needs_halving()]
        if not split:
            break
        mids = np.array([0.5 * (node.a[0] + node.b[0]) for node in split])
        vm, sm = modes_at(mids)
        frontier = []
        for node, mid, v, s in zip(split, mids.tolist(), vm, sm, strict=True):
            m = (mid, v, s)
            first, second = _Node(mass, node.a, m, node.budget), _Node(mass, m, node.b, node.budget)
            node.children = (first, second)
            frontier += [first, second]
    for t, node in roots_of.items():
        perm[t], clear[t] = node.resolve()
    return perm, clear


def match_across(mass: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """``(3,)`` the optimal MAC match of the ``(3, 3)`` eigenvectors ``before`` to those ``after``.

    Through an undamped lock-in window (spec section 14) the two locked modes' eigenvectors
    coincide at the window's ends: the branches that leave the window are those of the last
    stable point before it that the first stable point after it resembles most.
    """
    return _best(mac_matrices(mass, before[None], after[None])[0], maximize=True)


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
