"""Compiled inner loops of the correlated-field sampler (spec section 11): normals, DFT, marginal transform.

numba (a core dependency; the machine code is cached on disk after the first run) compiles the
truncated-normal transform's polynomial passes over the cells. Near zero they do the same
operations in the same order as the numpy reference in :mod:`squeal_model.correlated` (no fused
multiply-adds, no reassociation), so bit for bit its results, in one pass over memory instead of
some thirty; in the tails a second polynomial replaces ``ndtr`` and ``ndtri``. Without numba the
sampler uses its numpy path (``COMPILED`` is False). The normals of a unit's SFC64 generator are
numpy's ziggurat with the generator's step inlined (:func:`standard_normal`: the same numbers and
final state as ``Generator.standard_normal``, about a quarter faster); a sparse spectrum's DFT along
``z`` is summed in single precision (:func:`dft_rows`, tolerant plans only).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

try:  # pragma: no cover - exercised by whichever environment runs the tests
    from numba import njit as _compile

    COMPILED = True
except ImportError:  # pragma: no cover
    COMPILED = False

__all__ = ["COMPILED", "dft_rows", "standard_normal", "truncated_polynomials"]

_F = TypeVar("_F", bound=Callable[..., Any])


def _njit(f: _F) -> _F:
    """Compile ``f`` (numba, cached on disk, without the GIL: units run on threads) keeping its signature.

    No ``fastmath``: products and sums are rounded one by one, as numpy rounds them.
    """
    if not COMPILED:  # pragma: no cover
        return f
    try:
        return cast(_F, _compile(cache=True, nogil=True)(f))
    except RuntimeError:  # pragma: no cover - no writable cache location (a read-only install): compile per process
        return cast(_F, _compile(nogil=True)(f))


#: Cells evaluated together (the loop over them vectorises; the block stays in the L1 cache).
_BLOCK = 256


@_njit
def truncated_polynomials(
    x: np.ndarray,
    coef: np.ndarray,
    cut2: float,
    tail: np.ndarray,
    tail_lo: float,
    tail_hi: float,
    far: np.ndarray,
    tail_index: np.ndarray,
    tail_y: np.ndarray,
) -> int:
    """The truncated-normal transform's two polynomial pieces on flat ``x``, in place; returns the cells left.

    Near zero (``x_i^2 <= cut2``) ``x_i <- x_i p(x_i^2)``, ``p(s) = coef[-1] s^(K-1) + ... + coef[0]``
    by Horner's rule exactly as the numpy reference computes it (``acc = s * top + second``, then
    ``acc = acc * s + c`` for the remaining coefficients from the highest), on blocks of cells at a
    time (each step over a block is a vector loop). In the tails (``sqrt(cut2) < |x_i| <= tail_hi``)
    ``x_i <- sign(x_i) q(y)``, ``q`` the polynomial of coefficients ``tail`` (lowest first) in
    ``y = (|x_i| - mid) / half`` (``mid``, ``half`` the centre and half-width of ``[tail_lo, tail_hi]``),
    gathered into ``tail_index`` / ``tail_y`` (scratch, as long as ``x``) and evaluated by Horner's
    rule as a vector loop. The indices of the cells beyond ``tail_hi`` go to ``far`` in increasing
    order (their count is returned; those cells are left as they were).
    """
    n_coef = coef.shape[0]
    top = coef[n_coef - 1]
    second = coef[n_coef - 2]
    mid = 0.5 * (tail_lo + tail_hi)
    half = 0.5 * (tail_hi - tail_lo)
    s = np.empty(_BLOCK)
    acc = np.empty(_BLOCK)
    count = 0
    n_tail = 0
    n = x.shape[0]
    for a in range(0, n, _BLOCK):
        m = min(_BLOCK, n - a)
        for j in range(m):
            v = x[a + j]
            s[j] = v * v
            acc[j] = s[j] * top + second
        for k in range(n_coef - 3, -1, -1):
            c = coef[k]
            for j in range(m):
                acc[j] = acc[j] * s[j] + c
        for j in range(m):
            if s[j] <= cut2:
                x[a + j] = acc[j] * x[a + j]
            else:
                av = abs(x[a + j])
                if av <= tail_hi:
                    tail_index[n_tail] = a + j
                    tail_y[n_tail] = (av - mid) / half
                    n_tail += 1
                else:
                    far[count] = a + j
                    count += 1
    n_q = tail.shape[0]
    q = np.empty(n_tail)
    q[:] = tail[n_q - 1]
    for k in range(n_q - 2, -1, -1):
        c = tail[k]
        for t in range(n_tail):
            q[t] = q[t] * tail_y[t] + c
    for t in range(n_tail):
        i = tail_index[t]
        x[i] = q[t] if x[i] > 0 else -q[t]
    return count


@_njit
def dft_rows(
    er: np.ndarray, ei: np.ndarray, ar: np.ndarray, ai: np.ndarray, out: np.ndarray, shift: np.ndarray
) -> None:
    """``out[u, 0] + i out[u, 1] = E @ (ar[u] + i ai[u]) + shift[u]``: the DFT along ``z`` of a sparse spectrum.

    ``E = er + i ei`` is ``(nz, kz)``, ``ar``, ``ai`` are ``(units, kz, nx)`` (single precision, the
    rows of the spectrum after the FFT along ``x``), ``out`` is ``(units, 2, nz, nx)`` (double);
    ``shift`` ``(units, 2)`` is added to the real and the imaginary field. Each value is summed
    over ``j`` in increasing order in single precision (the loop over ``x`` is a vector loop).
    """
    units, kz, nx = ar.shape
    nz = er.shape[0]
    acc_r = np.empty(nx, dtype=np.float32)
    acc_i = np.empty(nx, dtype=np.float32)
    for u in range(units):
        for z in range(nz):
            acc_r[:] = 0.0
            acc_i[:] = 0.0
            for j in range(kz):
                cr = er[z, j]
                ci = ei[z, j]
                for x in range(nx):
                    vr = ar[u, j, x]
                    vi = ai[u, j, x]
                    acc_r[x] += cr * vr - ci * vi
                    acc_i[x] += cr * vi + ci * vr
            s_r = shift[u, 0]
            s_i = shift[u, 1]
            for x in range(nx):
                out[u, 0, z, x] = acc_r[x] + s_r
                out[u, 1, z, x] = acc_i[x] + s_i


# -- standard normals of an SFC64 generator, bit for bit numpy's ``Generator.standard_normal`` ------------------
_FI: np.ndarray
_KI: np.ndarray
_WI: np.ndarray
if COMPILED:  # numpy's ziggurat tables, as numba ships them for its own numpy-compatible generators
    from numba.np.random import _constants as _zig

    _FI, _KI, _WI = np.asarray(_zig.fi_double), np.asarray(_zig.ki_double), np.asarray(_zig.wi_double)
    _NOR_INV_R, _NOR_R = float(_zig.ziggurat_nor_inv_r), float(_zig.ziggurat_nor_r)
else:  # pragma: no cover
    _FI = _KI = _WI = np.zeros(256)
    _NOR_INV_R = _NOR_R = 0.0

_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)
_TO_DOUBLE = 1.0 / 9007199254740992.0


@_njit
def _sfc64_next(s: np.ndarray) -> np.uint64:
    """One 64-bit output of SFC64 with state ``s = (a, b, c, counter)`` (updated in place), as numpy's."""
    a, b, c, w = s[0], s[1], s[2], s[3]
    tmp = a + b + w
    s[3] = w + np.uint64(1)
    s[0] = b ^ (b >> np.uint64(11))
    s[1] = c + (c << np.uint64(3))
    s[2] = ((c << np.uint64(24)) | (c >> np.uint64(40))) + tmp
    return tmp  # type: ignore[no-any-return]


@_njit
def _sfc64_double(s: np.ndarray) -> float:
    return float(_sfc64_next(s) >> np.uint64(11)) * _TO_DOUBLE


@_njit
def sfc64_standard_normal(
    s: np.ndarray, out: np.ndarray, ki: np.ndarray, wi: np.ndarray, fi: np.ndarray, nor_r: float, nor_inv_r: float
) -> None:
    """Fill ``out`` with standard normals from the SFC64 state ``s`` (updated): numpy's ziggurat, step for step.

    The algorithm of numpy's ``random_standard_normal`` (256 layers, 52-bit mantissa, sign and layer
    from one 64-bit draw; the tail and wedge tests with further draws) on its tables, with SFC64's
    step inlined, so the normals and the final state are those of ``Generator(SFC64).standard_normal``.
    """
    mask = np.uint64(0xFF)
    one = np.uint64(1)
    for i in range(out.shape[0]):
        while True:
            r = _sfc64_next(s)
            idx = np.intp(r & mask)
            r = r >> np.uint64(8)
            sign = r & one
            rabs = (r >> one) & _MANTISSA
            x = float(rabs) * wi[idx]
            if sign == one:
                x = -x
            if rabs < ki[idx]:
                out[i] = x
                break
            if idx == 0:
                while True:
                    xx = -nor_inv_r * np.log1p(-_sfc64_double(s))
                    yy = -np.log1p(-_sfc64_double(s))
                    if yy + yy > xx * xx:
                        x = -(nor_r + xx) if (rabs >> np.uint64(8)) & one else nor_r + xx
                        break
                out[i] = x
                break
            if (fi[idx - 1] - fi[idx]) * _sfc64_double(s) + fi[idx] < np.exp(-0.5 * x * x):
                out[i] = x
                break


def standard_normal(rng: np.random.Generator, out: np.ndarray) -> None:
    """``rng.standard_normal(out=out)`` for an SFC64 generator, compiled: the same numbers, the same final state.

    ``out`` is a contiguous 1-D float64 array. Other bit generators (or without numba) use numpy itself.
    """
    bit = rng.bit_generator
    if not COMPILED or not isinstance(bit, np.random.SFC64):  # pragma: no cover
        rng.standard_normal(out=out)
        return
    state = bit.state
    s = np.array(state["state"]["state"], dtype=np.uint64)
    sfc64_standard_normal(s, out, _KI, _WI, _FI, _NOR_R, _NOR_INV_R)
    state["state"]["state"] = s
    bit.state = state
