"""Compiled inner loops of the correlated-field sampler (spec section 11): marginal transform, DFT.

numba (a core dependency; the machine code is cached on disk after the first run) compiles the
truncated-normal transform's pass over the cells. Near zero it does the same operations in the same
order as the numpy reference in :mod:`squeal_model.correlated` (no fused multiply-adds, no
reassociation), so bit for bit its results, in one pass over memory instead of some thirty; beyond
it, scipy's own ``ndtr`` and ``ndtri`` (``scipy.special.cython_special``, at the addresses numba's
``get_cython_function_address`` gives), so those cells are bit for bit the ufuncs' too. Without numba
the sampler uses its numpy path (``COMPILED`` is False). A sparse spectrum's DFT along ``z`` is summed
in single precision (:func:`dft_rows`, tolerant plans only).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numpy as np

try:  # pragma: no cover - exercised by whichever environment runs the tests
    from llvmlite import binding as _llvm  # type: ignore[import-untyped]
    from numba import njit as _compile
    from numba import types as _types
    from numba.extending import get_cython_function_address

    # scipy's own ndtr and ndtri, from scipy.special.cython_special (cpdef: ``double (double, int skip_dispatch)``;
    # ndtr is fused (complex, double), its double version ``__pyx_fuse_1ndtr``). Bound by symbol name rather than as
    # ctypes pointers, which numba would not cache on disk (0.7 s of compiling in every process instead).
    for _name, _export in (("ndtr", "__pyx_fuse_1ndtr"), ("ndtri", "ndtri")):
        _llvm.add_symbol(f"squeal_scipy_{_name}", get_cython_function_address("scipy.special.cython_special", _export))
    _ndtr: Any = _types.ExternalFunction("squeal_scipy_ndtr", _types.float64(_types.float64, _types.intc))
    _ndtri: Any = _types.ExternalFunction("squeal_scipy_ndtri", _types.float64(_types.float64, _types.intc))
    COMPILED = True
except (ImportError, ValueError):  # pragma: no cover - numba missing, or scipy without these exports
    COMPILED = False

__all__ = ["COMPILED", "dft_rows", "truncated_transform"]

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
def truncated_transform(x: np.ndarray, coef: np.ndarray, cut2: float, lo: float, span: float) -> None:
    """The truncated-normal transform ``F^-1(Phi(x))`` on flat ``x``, in place.

    Near zero (``x_i^2 <= cut2``) ``x_i <- x_i p(x_i^2)``, ``p(s) = coef[-1] s^(K-1) + ... + coef[0]``
    by Horner's rule exactly as the numpy reference computes it (``acc = s * top + second``, then
    ``acc = acc * s + c`` for the remaining coefficients from the highest), on blocks of cells at a
    time (each step over a block is a vector loop). Elsewhere ``x_i <- ndtri(ndtr(x_i) * span + lo)``
    with scipy's ``ndtr`` and ``ndtri``, the operations of the numpy reference in its order.
    """
    n_coef = coef.shape[0]
    top = coef[n_coef - 1]
    second = coef[n_coef - 2]
    s = np.empty(_BLOCK)
    acc = np.empty(_BLOCK)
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
                p = _ndtr(x[a + j], 1) * span
                p += lo
                x[a + j] = _ndtri(p, 1)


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
