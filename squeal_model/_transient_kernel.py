"""The compiled inner loop of the transient (spec section 15): exact propagation from kink to kink.

:mod:`squeal_model.transient` documents the method; this module holds its loop, compiled by
numba (a wheel from PyPI: no compiler on the user's machine; the machine code is cached
on disk after the first run). Without numba the same functions run as plain Python
(about a hundred times slower).

Layout of one hold (``mu`` and ``u`` fixed): the linear pieces are indexed by their run of
spring columns ``lo <= j < hi`` as ``hi`` when ``lo == 0`` (0 is no contact, ``m`` all) and
``m + lo`` when ``hi == m``; ``have[i]`` tells which are computed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np


def _plain(*args: Any, **kwargs: Any) -> Any:
    """``numba.njit``'s stand-in without numba: the functions run as they are."""
    if args and callable(args[0]):
        return args[0]
    return lambda f: f


try:  # pragma: no cover - exercised by whichever environment runs the tests
    from numba import njit as _compile

    COMPILED = True
except ImportError:  # pragma: no cover
    _compile = _plain
    COMPILED = False

_F = TypeVar("_F", bound=Callable[..., Any])


def _njit(f: _F) -> _F:
    """Compile ``f`` (numba, cached on disk, without the GIL: samples run on threads) keeping its signature."""
    try:
        return cast(_F, _compile(cache=True, nogil=True)(f))
    except RuntimeError:  # pragma: no cover - no writable cache location (a read-only install): compile per process
        return cast(_F, _compile(nogil=True)(f))


__all__ = [
    "COMPILED",
    "DONE",
    "FULL",
    "SINGULAR",
    "STOPPED",
    "STUCK",
    "run_hold",
]

DONE, STOPPED, FULL, SINGULAR, STUCK = 0, 1, 2, 3, 4
_GRID_PER_PERIOD = 32.0
_MAX_STALLS = 10_000

# indices of the scalar statistics array
S_PEAK_V, S_PEAK_V_T, S_MIN_COLS, S_SEPARATED, S_RUN_MAX, S_RUN_MAX_T, S_FIRST_KINK_T = 0, 1, 2, 3, 4, 5, 6
N_STATS = 7


@_njit
def _index(lo: int, hi: int, m: int) -> int:
    if lo == 0:
        return hi
    return m + lo


@_njit
def _candidates(lo: int, hi: int, m: int, col: np.ndarray, sign: np.ndarray, nlo: np.ndarray, nhi: np.ndarray) -> int:
    """The (at most two) columns that may change state next and the run after they do."""
    n = 0
    if hi > lo:  # a column that may open
        if lo == 0 and hi == m:
            col[n], sign[n], nlo[n], nhi[n] = 0, 1.0, 1, m
            n += 1
            if m > 1:
                col[n], sign[n], nlo[n], nhi[n] = m - 1, 1.0, 0, m - 1
                n += 1
        elif lo == 0:
            col[n], sign[n], nlo[n], nhi[n] = hi - 1, 1.0, 0, hi - 1
            n += 1
        else:
            col[n], sign[n], nlo[n], nhi[n] = lo, 1.0, lo + 1, m
            n += 1
    if hi - lo < m:  # a column that may close
        if hi == lo:
            col[n], sign[n], nlo[n], nhi[n] = 0, -1.0, 0, 1
            n += 1
            if m > 1:
                col[n], sign[n], nlo[n], nhi[n] = m - 1, -1.0, m - 1, m
                n += 1
        elif lo == 0:
            col[n], sign[n], nlo[n], nhi[n] = hi, -1.0, 0, hi + 1
            n += 1
        else:
            col[n], sign[n], nlo[n], nhi[n] = lo - 1, -1.0, lo - 1, m
            n += 1
    for i in range(n):
        if nlo[i] == nhi[i]:
            nlo[i] = 0
            nhi[i] = 0
    return n


@_njit
def _build(
    i: int,
    lo: int,
    hi: int,
    sysv: np.ndarray,
    c0: np.ndarray,
    c1: np.ndarray,
    c2: np.ndarray,
    mu: float,
    u: float,
    lam_t: np.ndarray,
    V_t: np.ndarray,
    Vinv_t: np.ndarray,
    zp_t: np.ndarray,
    s_t: np.ndarray,
) -> bool:
    """Compute piece ``i`` (run ``lo..hi``) into the tables; False when it is singular or defective."""
    kd, ks, ksx, ksxx, harm = sysv[0], sysv[1], sysv[2], sysv[3], sysv[4]
    md, mp, J = sysv[5], sysv[6], sysv[7]
    cd, cp, cphi = sysv[8], sysv[9], sysv[10]
    fy, fphi = sysv[11], sysv[12]
    s0 = c0[hi] - c0[lo]
    s1 = c1[hi] - c1[lo]
    s2 = c2[hi] - c2[lo]
    muh = mu * harm
    K = np.empty((3, 3))
    K[0, 0] = kd + s0
    K[0, 1] = -s0
    K[0, 2] = -s1
    K[1, 0] = -s0
    K[1, 1] = ks + s0
    K[1, 2] = ksx + s1
    K[2, 0] = -(s1 + muh * s0)
    K[2, 1] = ksx + s1 + muh * s0
    K[2, 2] = ksxx + s2 + muh * s1
    f = np.array([0.0, fy * u, fphi * u])
    if np.linalg.cond(K) > 1e14:
        return False
    qp = np.linalg.solve(K, f)
    F = np.zeros((6, 6), dtype=np.complex128)
    F[0, 3] = 1.0
    F[1, 4] = 1.0
    F[2, 5] = 1.0
    m = np.array([md, mp, J])
    for r in range(3):
        for c in range(3):
            F[3 + r, c] = -K[r, c] / m[r]
    F[3, 3] = -cd / md
    F[4, 4] = -cp / mp
    F[5, 5] = -cphi / J
    lam, V = np.linalg.eig(F)
    if np.linalg.cond(V) > 1e12:
        return False
    Vinv = np.linalg.inv(V)
    lam_t[i] = lam
    V_t[i] = V
    Vinv_t[i] = Vinv
    for r in range(3):
        zp_t[i, r] = qp[r]
        zp_t[i, 3 + r] = 0.0
    s_t[i, 0] = s0
    s_t[i, 1] = s1
    big = 0.0
    for k in range(6):
        a = abs(lam[k])
        if a > big:
            big = a
    s_t[i, 2] = 2.0 * math.pi / max(big, 1e-300) / _GRID_PER_PERIOD
    return True


@_njit
def _value(a: np.ndarray, lam: np.ndarray, tau: float) -> tuple[float, float]:
    f = 0j
    d = 0j
    for k in range(a.size):
        term = a[k] * np.exp(lam[k] * tau)
        f += term
        d += term * lam[k]
    return f.real, d.real


@_njit
def _root(a: np.ndarray, beta: float, lam: np.ndarray, lo: float, flo: float, hi: float, fhi: float) -> float:
    """Root of ``Re(sum a_k exp(lam_k tau)) + beta`` in ``[lo, hi]`` (signs of ``flo``, ``fhi`` differ)."""
    t = lo - flo * (hi - lo) / (fhi - flo) if fhi != flo else 0.5 * (lo + hi)
    if not (lo < t < hi):
        t = 0.5 * (lo + hi)
    for _ in range(100):
        f, d = _value(a, lam, t)
        f += beta
        if f == 0.0:
            return t
        if (f > 0.0) == (flo > 0.0):
            lo, flo = t, f
        else:
            hi = t
        tn = t - f / d if d != 0.0 else 0.5 * (lo + hi)
        if not (lo < tn < hi):
            tn = 0.5 * (lo + hi)
        if abs(tn - t) <= 1e-15 * (abs(t) + (hi - lo)):
            return tn
        if hi - lo <= 4e-16 * max(abs(hi), 1e-300):
            return hi
        t = tn
    return t


@_njit
def _first_root(
    a: np.ndarray, beta: float, lam: np.ndarray, ta: float, fa: float, da: float, tb: float, fb: float, db: float
) -> float:
    """First time in ``(ta, tb]`` where a switching function (``fa >= 0``) reaches zero, or -1."""
    al = a * lam
    if fb > 0.0:  # both ends positive: a dip below zero needs a minimum inside
        if not (da < 0.0 < db):
            return -1.0
        tm = _root(al, 0.0, lam, ta, da, tb, db)
        fm = _value(a, lam, tm)[0] + beta
        if fm > 0.0:
            return -1.0
        tb, fb = tm, fm
    if fb == 0.0:
        return tb
    if fa == 0.0:  # it left zero upwards and came back below within the sub-interval
        tm = ta
        if da > 0.0:
            dm = _value(a, lam, tb)[1]
            tm = _root(al, 0.0, lam, ta, da, tb, dm) if dm < 0.0 else 0.5 * (ta + tb)
        fm = _value(a, lam, tm)[0] + beta
        if fm <= 0.0:
            return tm
        ta, fa = tm, fm
    return _root(a, beta, lam, ta, fa, tb, fb)


@_njit
def _state_at(V: np.ndarray, c: np.ndarray, lam: np.ndarray, zp: np.ndarray, tau: float, out: np.ndarray) -> None:
    e = np.exp(lam * tau) * c
    for r in range(6):
        acc = 0j
        for k in range(6):
            acc += V[r, k] * e[k]
        out[r] = zp[r] + acc.real


@_njit
def run_hold(
    x: np.ndarray,
    c0: np.ndarray,
    c1: np.ndarray,
    c2: np.ndarray,
    sysv: np.ndarray,
    mu: float,
    u: float,
    t_end: float,
    state_z: np.ndarray,
    state_i: np.ndarray,
    state_t: np.ndarray,
    have: np.ndarray,
    lam_t: np.ndarray,
    V_t: np.ndarray,
    Vinv_t: np.ndarray,
    zp_t: np.ndarray,
    s_t: np.ndarray,
    record: bool,
    out_t: np.ndarray,
    out_z: np.ndarray,
    out_force: np.ndarray,
    out_cols: np.ndarray,
    out_next: np.ndarray,
    last: bool,
    ext_t: np.ndarray,
    ext_y: np.ndarray,
    ext_n: np.ndarray,
    stats: np.ndarray,
    y_eq: float,
    stop_at_first_peak: bool,
) -> int:
    """Propagate the state (``state_z``, run ``state_i``, time ``state_t``) to ``t_end`` with ``mu``, ``u`` held.

    Returns DONE, STOPPED (first peak found), FULL (extrema buffer full: call again with a
    larger one), SINGULAR (a singular or defective piece) or STUCK (a column that cannot
    settle). The state arrays are updated in place to where the run stopped.
    """
    m = x.size
    col = np.empty(2, dtype=np.int64)
    sign = np.empty(2)
    nlo = np.empty(2, dtype=np.int64)
    nhi = np.empty(2, dtype=np.int64)
    rows = np.empty((4, 6), dtype=np.complex128)
    slopes = np.empty((4, 6), dtype=np.complex128)
    beta = np.zeros(4)
    fa = np.empty(4)
    da = np.empty(4)
    fb = np.empty(4)
    db = np.empty(4)
    E = np.empty(6, dtype=np.complex128)
    step = np.empty(6, dtype=np.complex128)
    zs = np.empty(6)
    w = np.empty(6)
    t = state_t[0]
    z = state_z.copy()
    lo, hi = state_i[0], state_i[1]
    stalls = 0
    n_out = out_t.size
    while True:
        idx = _index(lo, hi, m)
        if not have[idx]:
            if not _build(idx, lo, hi, sysv, c0, c1, c2, mu, u, lam_t, V_t, Vinv_t, zp_t, s_t):
                state_z[:] = z
                state_i[0], state_i[1] = lo, hi
                state_t[0] = t
                return SINGULAR
            have[idx] = True
        lam = lam_t[idx]
        V = V_t[idx]
        zp = zp_t[idx]
        s0, s1, h = s_t[idx, 0], s_t[idx, 1], s_t[idx, 2]
        for r in range(6):
            w[r] = z[r] - zp[r]
        c = Vinv_t[idx] @ w.astype(np.complex128)
        nc = _candidates(lo, hi, m, col, sign, nlo, nhi)
        nf = nc + 2
        for i in range(nc):
            j = col[i]
            sg = sign[i]
            for k in range(6):
                rows[i, k] = sg * (V[0, k] - V[1, k] - x[j] * V[2, k]) * c[k]
            beta[i] = sg * (zp[0] - zp[1] - x[j] * zp[2])
        for k in range(6):
            rows[nc, k] = V[3, k] * c[k]  # v_d
            rows[nc + 1, k] = lam[k] * V[3, k] * c[k]  # a_d
        beta[nc] = 0.0
        beta[nc + 1] = 0.0
        for i in range(nf):
            fsum = 0j
            dsum = 0j
            for k in range(6):
                slopes[i, k] = rows[i, k] * lam[k]
                fsum += rows[i, k]
                dsum += slopes[i, k]
            fa[i] = fsum.real + beta[i]
            da[i] = dsum.real
        T = t_end - t
        event = -1
        event_tau = T
        immediate = -1
        for i in range(nc):
            if fa[i] <= 0.0:
                dd = 0j
                for k in range(6):
                    dd += slopes[i, k] * lam[k]
                if da[i] > 0.0 or (da[i] == 0.0 and dd.real >= 0.0):
                    fa[i] = 0.0  # it has just crossed and moves away: on its new side
                else:
                    immediate = i
                    break
        stopped = False
        ext_full = False
        if immediate >= 0:
            event, event_tau = immediate, 0.0
            stalls += 1
            if stalls > _MAX_STALLS:
                state_z[:] = z
                state_i[0], state_i[1] = lo, hi
                state_t[0] = t
                return STUCK
        elif T > 0.0:
            stalls = 0
            for k in range(6):
                E[k] = 1.0
                step[k] = np.exp(lam[k] * h)
            ta = 0.0
            n = 0
            found = False
            while ta < T and not found:
                n += 1
                tb = ta + h
                if tb >= T or n % 64 == 0:
                    tb = min(tb, T)
                    for k in range(6):
                        E[k] = np.exp(lam[k] * tb)
                else:
                    for k in range(6):
                        E[k] *= step[k]
                for i in range(nf):
                    fsum = 0j
                    dsum = 0j
                    for k in range(6):
                        fsum += rows[i, k] * E[k]
                        dsum += slopes[i, k] * E[k]
                    fb[i] = fsum.real + beta[i]
                    db[i] = dsum.real
                best = math.inf
                for i in range(nc):
                    if fb[i] <= 0.0 or (da[i] < 0.0 < db[i] and fa[i] > 0.0):
                        root = _first_root(rows[i], beta[i], lam, ta, fa[i], da[i], tb, fb[i], db[i])
                        if root >= 0.0 and root < best:
                            best = root
                            event = i
                if event >= 0:
                    event_tau = best
                    found = True
                if record:
                    # extrema of y_d (v_d = 0) and of v_d (a_d = 0) before the kink, in time order
                    r_d = -1.0
                    r_v = -1.0
                    wd, wv = nc, nc + 1
                    if fa[wd] * fb[wd] < 0.0 or (fb[wd] == 0.0 and fa[wd] != 0.0):
                        r_d = _root(rows[wd], 0.0, lam, ta, fa[wd], tb, fb[wd])
                        if r_d > event_tau:
                            r_d = -1.0
                    if fa[wv] * fb[wv] < 0.0 or (fb[wv] == 0.0 and fa[wv] != 0.0):
                        r_v = _root(rows[wv], 0.0, lam, ta, fa[wv], tb, fb[wv])
                        if r_v > event_tau:
                            r_v = -1.0
                    if r_v >= 0.0 and (r_d < 0.0 or r_v <= r_d):
                        _state_at(V, c, lam, zp, r_v, zs)
                        if abs(zs[3]) > stats[S_PEAK_V]:
                            stats[S_PEAK_V] = abs(zs[3])
                            stats[S_PEAK_V_T] = t + r_v
                        r_v = -1.0
                    if r_d >= 0.0:
                        if ext_n[0] >= ext_t.size:  # no room: stop before it, the caller grows the buffer
                            event, event_tau, stopped = -1, ta, True
                            found = True
                            ext_full = True
                        else:
                            _state_at(V, c, lam, zp, r_d, zs)
                            k_ = ext_n[0]
                            ext_t[k_] = t + r_d
                            ext_y[k_] = zs[0]
                            ext_n[0] = k_ + 1
                            env = abs(zs[0] - y_eq)
                            if env > stats[S_RUN_MAX]:
                                stats[S_RUN_MAX] = env
                                stats[S_RUN_MAX_T] = t + r_d
                            elif stop_at_first_peak and env < 0.5 * stats[S_RUN_MAX]:
                                event, event_tau, stopped = -1, r_d, True
                                found = True
                                ext_full = False
                    if r_v >= 0.0 and not stopped:
                        _state_at(V, c, lam, zp, r_v, zs)
                        if abs(zs[3]) > stats[S_PEAK_V]:
                            stats[S_PEAK_V] = abs(zs[3])
                            stats[S_PEAK_V_T] = t + r_v
                for i in range(nf):
                    fa[i] = fb[i]
                    da[i] = db[i]
                ta = tb
        # outputs in [t, t + event_tau) (closed at the end of the last hold or at a stop)
        if record:
            t1 = t + event_tau
            closed = stopped or (last and event < 0)
            j = out_next[0]
            while j < n_out and (out_t[j] < t1 or (closed and out_t[j] <= t1)):
                _state_at(V, c, lam, zp, out_t[j] - t, zs)
                for r in range(6):
                    out_z[j, r] = zs[r]
                out_force[j] = s0 * (zs[0] - zs[1]) - s1 * zs[2]
                out_cols[j] = hi - lo
                j += 1
            out_next[0] = j
        if event_tau > 0.0:
            _state_at(V, c, lam, zp, event_tau, zs)
            z[:] = zs
        t = t + event_tau
        if stopped:
            state_z[:] = z
            state_i[0], state_i[1] = lo, hi
            state_t[0] = t
            return FULL if ext_full else STOPPED
        if event < 0:
            state_z[:] = z
            state_i[0], state_i[1] = lo, hi
            state_t[0] = t_end
            return DONE
        lo, hi = nlo[event], nhi[event]
        if t < stats[S_FIRST_KINK_T]:
            stats[S_FIRST_KINK_T] = t
        n_now = hi - lo
        if n_now < stats[S_MIN_COLS]:
            stats[S_MIN_COLS] = n_now
        if n_now == 0:
            stats[S_SEPARATED] = 1.0
