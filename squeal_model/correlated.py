"""Correlated random stiffness fields on the cell centres (spec section 11).

``E_ij = T(g_ij)``: ``g`` is a stationary standard Gaussian field on the cell
centres with correlation ``rho(r)`` (``r`` the distance between centres) and
``T`` maps it to the marginal law (a Gaussian copula):

- kernels ``exponential`` ``rho = exp(-r / l)`` and ``squared-exponential``
  ``rho = exp(-(r / l)^2)``;
- marginals ``truncnormal`` ``E0 + sigma F^-1(Phi(g))`` (``F`` the standard normal
  truncated to +-3, the paper's law) and ``lognormal`` ``exp(m + s g)`` with mean
  ``E0`` and standard deviation ``sigma``.

The cells get exactly the kernel's covariance. One of four exact methods is
chosen per grid and ``l`` (:class:`Embedding` says which, and bounds the
largest error of any covariance entry, which comes from round-off only):

``independent``
    ``rho`` at the smallest lag between two cells is below ``1e-16``: the
    covariance matrix is the identity to double precision (``l -> 0``). With the
    truncated-normal marginal the cells are then drawn from ``F`` itself: normals
    with every value beyond +-3 redrawn (exactly ``F``; no transform needed), and
    :meth:`CorrelatedSampler.gaussian` gives ``Phi^-1(F(t))`` of them.
``circulant``
    Circulant embedding: the grid's covariance is the top-left block of a
    block-circulant matrix on a periodic grid of ``mz x mx`` points whose
    eigenvalues (one FFT of its first row) are all non-negative; one complex
    FFT of white noise weighted by their square roots gives two independent
    fields (its real and imaginary parts). The periodic grid has the
    minimal ``2 (n - 1)`` points per axis, or ``n - 1 + reach`` when ``rho`` falls
    below ``1e-16`` within ``reach < n - 1`` steps (every lag that wraps around then
    has ``rho <= 1e-16`` both ways: an error of at most ``1e-16``), and grows while
    an eigenvalue is negative. The smallest eigenvalues whose sum is at most
    ``1e-14 M`` (round-off: every covariance entry moves by at most ``1e-14``) get
    no noise, so a smooth kernel draws only the frequencies that matter (the
    squared exponential at ``l = 1 mm``: 9 776 normals per sample instead of 240 000).
``cutoff-circulant``
    For long exponential correlations no periodic grid of moderate size works.
    Then the embedded function is ``rho(r) - c`` up to the largest distance
    ``D`` between two cells, continued beyond ``D`` by ``b (R - r)^2 / r`` to zero
    at ``R`` (value and slope continuous at ``D``; Gneiting et al. 2006,
    "cut-off embedding"), on a periodic grid of at least ``2 R`` per axis. The
    constant ``c >= 0`` is added back as one shared normal per sample (a
    covariance ``c`` between every two cells), so the cells' covariance is
    ``rho`` exactly. Several ``R`` are tried; the first whose eigenvalues are
    non-negative is used.
``kronecker``
    The squared exponential is separable, ``rho = rho_x(dx) rho_z(dz)``; the
    covariance is ``C_z (x) C_x`` and ``g = A_z W A_x^T`` with ``A A^T = C`` from each
    factor's pivoted Cholesky decomposition, stopped once the remainder's diagonal
    (a positive semi-definite remainder: its largest entry) is at most ``1e-13``,
    round-off of a numerically singular factor; the bound is the sum of the two.
    Used when the minimal circulant embedding is not valid (long correlation);
    the rank is then small.

``field_tolerance`` (spec section 11, amendment of 2026-12-18; default 0, exact) is a budget on
the error of any covariance entry: :func:`_tolerant_plan` picks the cheapest plan whose computed
bound is within it (smallest eigenvalues dropped, a smaller periodic grid, independent cells,
low-rank Kronecker factors, single-precision transforms whose rounding a tenth of the budget
covers: :func:`_single_rounding`), and :class:`Embedding` reports the bound reached. For the
exponential kernel at long ``l`` (a periodic grid of at least ``2 (n - 1)`` points per axis: four
times the cells' normals) it may split ``rho`` into a short-range part on a small periodic grid and
a smooth long-range part with few frequencies (``split-circulant``, :func:`_split_plan`), whose
bound is measured at every lag between two cells.

Random numbers: each *unit* (one sample, or a pair of samples ``2u, 2u + 1`` for
the circulant methods) draws its normals from its own generator,
``SFC64(SeedSequence(seed, spawn_key=(u // 256, u % 256)))`` (:func:`unit_generator`:
child ``u % 256`` of block ``u // 256`` of the studies' scheme, ``squeal_model._streams``).
A sample's field therefore does not depend on how a study is chunked, and the units
of a range are drawn and transformed on several threads (``threads``) with the same
result. ``SFC64`` draws normals about twice as fast as ``PCG64`` here (``Generator.standard_normal``
into the unit's row of a preallocated block).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.fft as sfft
from scipy.special import erfc, erfcx, ndtr, ndtri

from ._checks import real, whole
from ._field_kernel import COMPILED, dft_rows, truncated_transform
from ._streams import RNG_BLOCK
from ._threads import Threads, study_threads
from .errors import InvalidParameterError
from .fields import TRUNCATION
from .params import ModelParams

__all__ = [
    "KERNELS",
    "MARGINALS",
    "CorrelatedSampler",
    "Embedding",
    "correlation",
    "validate_correlated",
    "validate_field_tolerance",
]

KERNELS = ("exponential", "squared-exponential")
MARGINALS = ("truncnormal", "lognormal")

#: Correlations at or below this between any two cells are treated as zero (double precision).
_INDEPENDENT_RHO = 1e-16
#: Negative embedding eigenvalues down to this fraction of the largest are round-off (clipped).
_ROUNDOFF = 1e-13
#: Largest remainder diagonal of an exact Kronecker factor's pivoted Cholesky (round-off; ``rho(0) = 1``).
_KRON_BUDGET = 1e-13
#: Largest covariance-entry error accepted from clipping (round-off only).
_MAX_ERROR = 1e-9
#: Periodic-grid growth factors (times the minimal ``2 (n - 1)``) tried for the plain embedding.
_GROWTH = (1.0, 1.5, 2.0)
#: Cut-off radii ``R / D`` tried for the cut-off embedding.
_CUTOFF_RADII = (1.05, 1.1, 1.2, 1.5, 2.0, 3.0)
#: Sum of the dropped smallest embedding eigenvalues, over ``M``: bound on the covariance error it adds.
_DROP_ERROR = 1e-14
#: Largest periodic grid (points) of an embedding.
_MAX_EMBEDDING = 16_000_000
#: Numbers drawn per sub-batch and thread (bounds memory: 8 bytes each).
_SUB_BATCH_NUMBERS = 2_000_000
#: Multiply-adds of one matrix product that OpenBLAS computes on the calling thread.
_BLAS_ONE_THREAD = 65536 * 4
#: Threads of a sampler by default: the machine's cores, at most 4.
_DEFAULT_THREADS = max(1, min(4, os.cpu_count() or 1))
_PHI_LO = float(ndtr(-TRUNCATION))
_PHI_SPAN = float(ndtr(TRUNCATION) - ndtr(-TRUNCATION))
#: ``|g|`` up to which the truncated-normal transform is a polynomial (beyond it: ``ndtr`` and ``ndtri``).
_POLY_CUT = 2.0
#: Degree of that polynomial (odd: the transform is odd).
_POLY_DEGREE = 27
#: Largest error of the polynomial against ``ndtri(Phi_lo + span ndtr(g))`` in double precision,
#: in units of sigma (checked on a dense grid by the tests).
TRANSFORM_ERROR = 1e-13
#: Cells transformed per vectorised pass (a few arrays of this size stay in cache).
_TRANSFORM_CHUNK = 131072
_MIN_L = 1e-9
_MAX_L = 1e3


def _exact_truncated_unit(g: np.ndarray) -> np.ndarray:
    """``F^-1(Phi(g))`` by ``ndtr`` and ``ndtri``, in place."""
    ndtr(g, out=g)
    g *= _PHI_SPAN
    g += _PHI_LO
    return ndtri(g, out=g)


def _odd_transform_coefficients() -> np.ndarray:
    """Monomial coefficients ``a_k`` of ``F^-1(Phi(g)) ~ g sum_k a_k g^(2k)`` on ``|g| <= _POLY_CUT``.

    The Chebyshev interpolant of degree ``_POLY_DEGREE`` of the exact transform; its even
    coefficients vanish to round-off (the transform is odd) and are dropped.
    """
    cheb = np.polynomial.Chebyshev.interpolate(
        lambda g: _exact_truncated_unit(np.array(g, dtype=float)), _POLY_DEGREE, domain=[-_POLY_CUT, _POLY_CUT]
    )
    mono = cheb.convert(kind=np.polynomial.Polynomial, domain=[-_POLY_CUT, _POLY_CUT], window=[-_POLY_CUT, _POLY_CUT])
    return np.asarray(mono.coef[1::2], dtype=float)


_TRANSFORM_ODD = _odd_transform_coefficients()


def truncated_unit(g: np.ndarray) -> np.ndarray:
    """``F^-1(Phi(g))``, ``F`` the standard normal truncated to +-3 (in place if ``g`` is C-contiguous).

    For ``|g| <= 2`` (95 % of the cells) an odd polynomial of degree 27, the Chebyshev
    interpolant of ``ndtri(Phi(-3) + (Phi(3) - Phi(-3)) ndtr(g))``, within
    :data:`TRANSFORM_ERROR` (1e-13) of that formula; beyond ``|g| = 2`` the formula itself
    (scipy's ``ndtr`` and ``ndtri``). ``Phi(g)`` is used directly: near ``Phi = 1`` its
    absolute precision (1e-16) moves ``F^-1`` by at most ``1e-16 span / phi(3)`` (2e-14), the
    truncation keeping every value inside ``ndtri``'s well-conditioned range. The pass runs
    compiled (numba, :mod:`._field_kernel`: one pass over the cells, calling scipy's ``ndtr``
    and ``ndtri`` beyond ``|g| = 2``), bit for bit the numpy reference
    :func:`_truncated_unit_numpy`; the result of a cell does not depend on the chunking.
    """
    if not COMPILED:  # pragma: no cover - numba missing
        return _truncated_unit_numpy(g)
    g = np.ascontiguousarray(g, dtype=float)
    truncated_transform(g.reshape(-1), _TRANSFORM_ODD, _POLY_CUT * _POLY_CUT, _PHI_LO, _PHI_SPAN)
    return g


def _truncated_unit_numpy(g: np.ndarray) -> np.ndarray:
    """:func:`truncated_unit` by numpy operations (the reference of the compiled pass; numba missing)."""
    g = np.ascontiguousarray(g, dtype=float)
    flat = g.reshape(-1)
    coef = _TRANSFORM_ODD
    top, second, rest = coef[-1], coef[-2], coef[-3::-1]
    size = min(flat.size, _TRANSFORM_CHUNK)
    s_buf, acc_buf, far_buf = np.empty(size), np.empty(size), np.empty(size, dtype=bool)
    for a in range(0, flat.size, _TRANSFORM_CHUNK):
        x = flat[a : a + _TRANSFORM_CHUNK]
        s, acc, far_mask = s_buf[: x.size], acc_buf[: x.size], far_buf[: x.size]
        np.multiply(x, x, out=s)
        np.greater(s, _POLY_CUT * _POLY_CUT, out=far_mask)
        far = np.flatnonzero(far_mask)
        outside = _exact_truncated_unit(x[far])
        np.multiply(s, top, out=acc)
        acc += second
        for c in rest:
            acc *= s
            acc += c
        np.multiply(acc, x, out=x)
        x[far] = outside
    return g


def _inverse_truncated_unit(t: np.ndarray) -> np.ndarray:
    """``Phi^-1(F(t))``: the standard normal ``g`` whose transform is ``t`` (a new array)."""
    g = ndtr(t)
    g -= _PHI_LO
    g /= _PHI_SPAN
    return np.asarray(ndtri(g, out=g))


def _redraw_beyond_truncation(rng: np.random.Generator, x: np.ndarray) -> None:
    """Replace every value of ``x`` outside +-3 by further normals of ``rng`` until none is left (in place).

    Normals conditioned on ``|g| <= 3``: exactly the truncated normal ``F`` (0.27 % are redrawn).
    """
    far = np.flatnonzero(np.abs(x) > TRUNCATION)
    while far.size:
        x[far] = rng.standard_normal(far.size)
        far = far[np.abs(x[far]) > TRUNCATION]


def correlation(kernel: str, r_m: np.ndarray, correlation_m: float) -> np.ndarray:
    """``rho(r)`` of a kernel at distances ``r_m`` (m) for correlation length ``correlation_m`` (m)."""
    r = np.asarray(r_m, dtype=float) / correlation_m
    if kernel == "exponential":
        return np.exp(-r)
    if kernel == "squared-exponential":
        return np.exp(-(r * r))
    raise InvalidParameterError("kernel", f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")


def validate_correlated(
    params: ModelParams, sigma_pa: float, kernel: str, correlation_m: float, marginal: str
) -> tuple[float, float]:
    """Check a correlated field's settings; return ``(sigma_pa, correlation_m)`` as floats."""
    if kernel not in KERNELS:
        raise InvalidParameterError("kernel", f"unknown kernel {kernel!r}; known: {', '.join(KERNELS)}")
    if marginal not in MARGINALS:
        raise InvalidParameterError("marginal", f"unknown marginal {marginal!r}; known: {', '.join(MARGINALS)}")
    sigma = real("sigma_pa", sigma_pa, minimum=0.0, what="standard deviation")
    length = real("correlation_m", correlation_m, what="correlation length")
    if marginal == "truncnormal" and params.young_modulus_pa - TRUNCATION * sigma < 0:
        raise InvalidParameterError(
            "sigma_pa",
            f"E0 - 3 sigma = {(params.young_modulus_pa - 3 * sigma) / 1e6:g} MPa is negative "
            f"(E0 = {params.young_modulus_pa / 1e6:g} MPa, sigma = {sigma / 1e6:g} MPa); "
            f"use sigma <= E0 / 3 = {params.young_modulus_pa / 3e6:g} MPa or the lognormal marginal",
        )
    if not _MIN_L <= length <= _MAX_L:
        raise InvalidParameterError(
            "correlation_m", f"correlation length must be between {_MIN_L:g} m and {_MAX_L:g} m, got {length:g} m"
        )
    return sigma, length


def validate_field_tolerance(field_tolerance: object) -> float:
    """Check a ``field_tolerance`` (spec section 11 amendment): a finite number, ``0 <= t < 1``; return it as a float.

    ``0`` is exact (the default). Above 0 the sampler may give each covariance entry an
    error of at most ``t`` (the correlation is 1 at distance 0, so ``t`` is also the fraction
    of the trace of the embedding or factor whose smallest eigenvalues it drops).
    """
    if isinstance(field_tolerance, bool) or not isinstance(field_tolerance, int | float | np.integer | np.floating):
        raise InvalidParameterError("field_tolerance", f"must be a number (0 = exact), got {field_tolerance!r}")
    value = float(field_tolerance)
    if not math.isfinite(value) or not 0.0 <= value < 1.0:
        raise InvalidParameterError(
            "field_tolerance",
            f"must be finite, at least 0 (exact) and below 1 (a fraction of the covariance trace), got {value:g}",
        )
    return value


@dataclass(frozen=True, slots=True)
class Embedding:
    """How the Gaussian field of a grid and correlation length is drawn.

    Attributes
    ----------
    method
        ``"independent"``, ``"circulant"``, ``"cutoff-circulant"``, ``"kronecker"`` or (tolerant plans of the
        exponential kernel only) ``"split-circulant"``.
    shape
        Periodic grid ``(mz, mx)`` of a circulant method (the short part's of ``split-circulant``),
        factor ranks ``(rz, rx)`` of ``kronecker``, the cell grid ``(nz, nx)`` of ``independent``.
    min_eigenvalue_ratio
        Smallest over largest eigenvalue of the embedding (or factors) before clipping.
    covariance_error
        Bound on the largest error of any cell-pair covariance (from clipped
        round-off eigenvalues; ``rho`` itself for ``independent``).
    shift
        The constant ``c`` of ``cutoff-circulant`` (0 otherwise).
    numbers_per_sample
        Standard normals drawn per sample.
    field_tolerance
        The sampler's ``field_tolerance`` (0: exact). Above 0 ``covariance_error`` is the
        bound reached with it: at most ``field_tolerance``, or the exact method's round-off bound
        (at most 1e-9) when no cheaper plan stays within a tolerance that small.
    """

    method: str
    shape: tuple[int, int]
    min_eigenvalue_ratio: float
    covariance_error: float
    shift: float
    numbers_per_sample: int
    field_tolerance: float = 0.0


def _lags(n: int, m: int, step: float) -> np.ndarray:
    """Minimum-image distances of ``m`` periodic points spaced ``step`` (m)."""
    i = np.arange(m)
    return np.minimum(i, m - i) * step


def _periodic_eigenvalues(first_row: np.ndarray) -> np.ndarray:
    return np.asarray(sfft.fft2(first_row, workers=1).real)


@dataclass(frozen=True, slots=True)
class _Circulant:
    """Circulant embedding on an ``mz x mx`` periodic grid, white noise on the kept frequencies only.

    ``scale`` is ``sqrt(lambda / M)`` of the kept frequencies (``rows``, ``cols`` into the
    periodic grid; all of them, in row-major order, for the ``dense`` layout).
    """

    scale: np.ndarray  # (K,)
    rows: np.ndarray  # (K,) kz of each kept frequency
    cols: np.ndarray  # (K,) kx of each kept frequency
    kz: np.ndarray  # the distinct kz (rows of the periodic grid with a kept frequency)
    row_of: np.ndarray  # (K,) index of each kept frequency's kz in ``kz``
    shape: tuple[int, int]
    shift: float
    nz: int
    nx: int
    #: "dense" (every frequency), "scatter" (into the full grid), "rows" (only rows with one), "dft", "matmul"
    layout: str
    #: ``field_tolerance`` plans only: transforms in single precision (complex64), and for the ``dft`` layout the
    #: ``(nz, kz)`` matrix ``exp(-2 pi i kz z / mz)`` that replaces the FFT along ``z`` (few rows of the spectrum)
    single: bool = False
    dft_z: np.ndarray | None = None
    #: ``matmul`` layout: for each pair of rows ``{kz, -kz}`` (or row 0 / ``mz / 2`` alone) the index of ``kz`` and of
    #: ``-kz`` (-1 alone) into ``kz``; ``dft_z`` is then the real ``(nz, 2 pairs)`` matrix ``[cos | sin]``
    pairs_z: np.ndarray | None = None

    samples_per_unit = 2

    @property
    def numbers_per_unit(self) -> int:
        return 2 * self.scale.size + (2 if self.shift > 0 else 0)

    def fields(self, w: np.ndarray) -> np.ndarray:
        u, k = w.shape[0], self.scale.size
        if self.layout == "dft":  # few rows: the DFT along z as sums (compiled), straight into the fields
            a = self._row_transforms(w)
            out = np.empty((u, 2, self.nz, self.nx))
            shift = np.zeros((u, 2))
            if self.shift > 0:
                shift[:] = math.sqrt(self.shift) * w[:, 2 * k :]
            ar, ai = np.ascontiguousarray(a.real), np.ascontiguousarray(a.imag)
            assert self.dft_z is not None
            dft_rows(self.dft_z.real.copy(), self.dft_z.imag.copy(), ar, ai, out, shift)
            return out.reshape(2 * u, self.nz, self.nx)
        y = self.transform(w)
        out = np.empty((u, 2, self.nz, self.nx))
        out[:, 0] = y.real
        out[:, 1] = y.imag
        if self.shift > 0:
            out += math.sqrt(self.shift) * w[:, 2 * k :, None, None]
        return out.reshape(2 * u, self.nz, self.nx)

    def _noise(self, w: np.ndarray) -> np.ndarray:
        """The weighted white noise ``sqrt(lambda / M) xi`` of the kept frequencies, ``(units, K)`` (in ``w``)."""
        # consecutive pairs of normals are the real and imaginary parts of the white noise
        xi = w[:, : 2 * self.scale.size].view(complex)
        xi *= self.scale  # in place: ``w`` is the sampler's scratch buffer
        return xi

    def _row_transforms(self, w: np.ndarray) -> np.ndarray:
        """Sparse spectrum: the FFT along ``x`` of the rows that hold a kept frequency, ``(units, rows, nx)``."""
        ctype = np.complex64 if self.single else complex
        a = np.zeros((w.shape[0], self.kz.size, self.shape[1]), dtype=ctype)
        a[:, self.row_of, self.cols] = self._noise(w)
        return sfft.fft(a, axis=2, workers=1, overwrite_x=True)[:, :, : self.nx]

    def transform(self, w: np.ndarray) -> np.ndarray:
        """The complex field ``(units, nz, nx)`` (real and imaginary parts: two samples) without the shift."""
        u, (mz, mx) = w.shape[0], self.shape
        ctype = np.complex64 if self.single else complex
        if self.layout in ("dense", "scatter"):
            xi = self._noise(w)
            if self.layout == "dense":
                grid = xi.reshape(u, mz, mx).astype(ctype, copy=False)
            else:
                grid = np.zeros((u, mz, mx), dtype=ctype)
                grid[:, self.rows, self.cols] = xi
            # two 1-D passes: only the first nz rows are needed from the second
            y = sfft.fft(grid, axis=1, workers=1, overwrite_x=True)[:, : self.nz, :]
            return sfft.fft(y, axis=2, workers=1, overwrite_x=True)[:, :, : self.nx]
        a = self._row_transforms(w)
        if self.layout == "matmul":
            return self._matmul_z(a)
        full = np.zeros((u, mz, self.nx), dtype=ctype)
        full[:, self.kz] = a
        return sfft.fft(full, axis=1, workers=1, overwrite_x=True)[:, : self.nz]

    def _matmul_z(self, a: np.ndarray) -> np.ndarray:
        """The DFT along ``z`` of the row transforms ``a`` as real matrix products (BLAS): ``(units, nz, 2 nx)``.

        Rows ``kz`` and ``-kz`` have conjugate phases, so with ``P = A_kz + A_-kz``, ``Q = A_kz - A_-kz`` the
        field is ``Re y = C Re P + S Im Q``, ``Im y = C Im P - S Re Q`` (``C``, ``S``: cosines and sines of
        ``2 pi z kz / mz``): one real product ``[C | S] [[Re P, Im P], [Im Q, -Re Q]]``, half the work of a
        complex one. Returns ``[Re y | Im y]`` along the last axis.
        """
        assert self.dft_z is not None and self.pairs_z is not None
        u, nx = a.shape[0], self.nx
        first, second = self.pairs_z
        alone = second < 0
        other = a[:, np.where(alone, first, second)]
        other[:, alone] = 0.0
        p = a[:, first]
        q = p - other
        p += other
        n = first.size
        b = np.empty((u, 2 * n, 2 * nx), dtype=self.dft_z.dtype)
        b[:, :n, :nx], b[:, :n, nx:] = p.real, p.imag
        b[:, n:, :nx], b[:, n:, nx:] = q.imag, q.real
        np.negative(b[:, n:, nx:], out=b[:, n:, nx:])
        y = np.empty((u, self.nz, 2 * nx), dtype=self.dft_z.dtype)
        # blocks small enough for OpenBLAS to compute each on the calling thread, taller than wide
        cells = max(1, _BLAS_ONE_THREAD // (2 * n))
        cols = max(1, min(2 * nx, math.isqrt(cells // 4)))
        step = max(1, cells // cols)
        for z0 in range(0, self.nz, step):
            for x0 in range(0, 2 * nx, cols):
                np.matmul(self.dft_z[z0 : z0 + step], b[:, :, x0 : x0 + cols], out=y[:, z0 : z0 + step, x0 : x0 + cols])
        return y


def _dft_pairs(kz: np.ndarray, mz: int, nz: int, dtype: type) -> tuple[np.ndarray, np.ndarray]:
    """``[cos | sin]`` of ``2 pi z kz / mz`` (``(nz, 2 pairs)``) and the pairs ``{kz, -kz}`` of rows (``_matmul_z``).

    ``kz`` must hold ``-kz`` of each of its rows (the kept frequencies come in pairs ``{k, -k}``).
    """
    partner = (-kz) % mz
    lead = kz <= partner
    first = np.flatnonzero(lead)
    second = np.searchsorted(kz, partner[first])
    if not np.array_equal(kz[np.minimum(second, kz.size - 1)], partner[first]):
        raise ValueError("rows of the spectrum without their partner -kz")  # pragma: no cover - by construction
    second = np.where(partner[first] == kz[first], -1, second)
    phase = 2.0 * math.pi * (np.arange(nz)[:, None] * kz[first][None, :] % mz) / mz  # exact integer phases
    cs: np.ndarray = np.concatenate([np.cos(phase), np.sin(phase)], axis=1).astype(dtype)
    return cs, np.stack([first, second])


@dataclass(frozen=True, slots=True)
class _Split:
    """The sum of two independent circulant fields (``short`` and ``long``) drawn from one unit's normals.

    ``field_tolerance`` plans of the exponential kernel only (:func:`_split_plan`): ``short`` draws
    the short-range part of ``rho`` on a small periodic grid, ``long`` its smooth long-range part
    (a sparse spectrum: ``matmul`` layout; its shift, if any, is the cut-off embedding's constant).
    """

    short: _Circulant
    long: _Circulant

    samples_per_unit = 2

    @property
    def numbers_per_unit(self) -> int:
        return self.short.numbers_per_unit + self.long.numbers_per_unit

    def fields(self, w: np.ndarray) -> np.ndarray:
        u, n, (nz, nx) = w.shape[0], self.short.numbers_per_unit, (self.short.nz, self.short.nx)
        y = self.short.transform(w[:, :n])
        smooth = self.long.transform(w[:, n:])  # [Re | Im] along x (matmul layout)
        out = np.empty((u, 2, nz, nx))
        np.add(y.real, smooth[:, :, :nx], out=out[:, 0])
        np.add(y.imag, smooth[:, :, nx:], out=out[:, 1])
        if self.long.shift > 0:
            out += math.sqrt(self.long.shift) * w[:, n + 2 * self.long.scale.size :, None, None]
        return out.reshape(2 * u, nz, nx)


@dataclass(frozen=True, slots=True)
class _Kronecker:
    az: np.ndarray  # (nz, rz)
    ax_t: np.ndarray  # (rx, nx)

    samples_per_unit = 1

    @property
    def numbers_per_unit(self) -> int:
        return int(self.az.shape[1] * self.ax_t.shape[0])

    def fields(self, w: np.ndarray) -> np.ndarray:
        (nz, rz), (rx, nx) = self.az.shape, self.ax_t.shape
        W = w.reshape(w.shape[0], rz, rx)
        # stacked matmul: BLAS calls per sample, so a sample's rounding does not depend on the batch;
        # in row blocks small enough for OpenBLAS to run each on the calling thread (above about
        # 2.6e5 multiply-adds it wakes its own threads, which only contend with the sampler's)
        left = np.matmul(self.az, W)  # (u, nz, rx)
        fields = np.empty((w.shape[0], nz, nx))
        rows = max(1, _BLAS_ONE_THREAD // (nx * rx))
        for r0 in range(0, nz, rows):
            np.matmul(left[:, r0 : r0 + rows], self.ax_t, out=fields[:, r0 : r0 + rows])
        return fields


@dataclass(frozen=True, slots=True)
class _Independent:
    nz: int
    nx: int

    samples_per_unit = 1

    @property
    def numbers_per_unit(self) -> int:
        return self.nz * self.nx

    def fields(self, w: np.ndarray) -> np.ndarray:
        return w.reshape(w.shape[0], self.nz, self.nx)


_Plan = _Circulant | _Split | _Kronecker | _Independent


def unit_generator(seed: int, unit: int) -> np.random.Generator:
    """Generator of unit ``unit`` of stream ``seed``: ``SFC64`` seeded by child ``unit % 256`` of block ``unit // 256``.

    That is ``SeedSequence(seed, spawn_key=(unit // RNG_BLOCK, unit % RNG_BLOCK))``, the
    ``unit % 256``-th child of the sequence of block ``unit // 256`` of :mod:`._streams`.
    """
    block, child = divmod(unit, RNG_BLOCK)
    return np.random.Generator(np.random.SFC64(np.random.SeedSequence(seed, spawn_key=(block, child))))


def _circulant_plan(
    rho: Callable[[np.ndarray], np.ndarray], nz: int, nx: int, dz: float, dx: float, mz: int, mx: int
) -> tuple[np.ndarray, float, float]:
    """Eigenvalues of the embedding of ``rho`` on an ``mz x mx`` periodic grid; ratio and error bound."""
    r = np.hypot(_lags(nz, mz, dz)[:, None], _lags(nx, mx, dx)[None, :])
    lam = _periodic_eigenvalues(rho(r))
    ratio = float(lam.min() / lam.max())
    error = float(-lam[lam < 0].sum() / lam.size)
    return lam, ratio, error


def _accept(lam: np.ndarray, ratio: float, error: float) -> bool:
    return ratio >= -_ROUNDOFF and error <= _MAX_ERROR


def _reach(rho: Callable[[np.ndarray], np.ndarray], step: float) -> int:
    """Smallest whole number of steps ``r`` with ``rho(r step) <= 1e-16`` (``rho`` decreasing)."""
    hi = 1
    while float(rho(np.array(hi * step))[()]) > _INDEPENDENT_RHO:
        hi *= 2
        if hi > 1 << 40:
            return hi
    lo = hi // 2  # rho(lo step) > 1e-16 (or lo = 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if float(rho(np.array(mid * step))[()]) > _INDEPENDENT_RHO:
            lo = mid
        else:
            hi = mid
    return hi


def _exact_plan(params: ModelParams, kernel: str, length: float) -> tuple[_Plan, Embedding]:
    nz, nx, dz, dx = params.nz, params.nx, params.dz_m, params.dx_m

    def rho(r: np.ndarray) -> np.ndarray:
        return correlation(kernel, r, length)

    nearest = float(rho(np.array(min(dx, dz)))[()])
    if nearest <= _INDEPENDENT_RHO:
        return _Independent(nz, nx), Embedding("independent", (nz, nx), 1.0, nearest, 0.0, nz * nx)

    def circulant(lam: np.ndarray, ratio: float, error: float, shift: float, method: str) -> tuple[_Plan, Embedding]:
        m = lam.size
        flat = np.clip(lam, 0.0, None).ravel()
        # drop the smallest eigenvalues while their sum stays within _DROP_ERROR (times M): each
        # covariance entry is (1 / M) sum_k lambda_k e^(i theta_k), so it moves by at most that much
        order = np.argsort(flat, kind="stable")
        dropped = int(np.searchsorted(np.cumsum(flat[order]), _DROP_ERROR * m, side="right"))
        keep = np.sort(order[dropped:])
        error += float(flat[order[:dropped]].sum()) / m
        mz, mx = lam.shape
        rows, cols = np.divmod(keep, mx)
        kz, row_of = np.unique(rows, return_inverse=True)
        # the FFT skips the rows without a kept frequency when they are at least half of them
        layout = "dense" if keep.size == m else "rows" if 2 * kz.size <= mz else "scatter"
        plan = _Circulant(np.sqrt(flat[keep] / m), rows, cols, kz, row_of, (mz, mx), shift, nz, nx, layout)
        numbers = plan.numbers_per_unit // 2
        return plan, Embedding(method, (mz, mx), ratio, error, shift, numbers)

    # smallest periodic grid: 2 (n - 1) points per axis, or fewer when rho has fallen below
    # 1e-16 within the grid (every lag that wraps around then has rho <= 1e-16 both ways)
    reach_z, reach_x = _reach(rho, dz), _reach(rho, dx)
    short_z, short_x = nz - 1 + reach_z < 2 * (nz - 1), nx - 1 + reach_x < 2 * (nx - 1)
    if short_z or short_x:
        mz = sfft.next_fast_len(min(2 * (nz - 1), nz - 1 + reach_z))
        mx = sfft.next_fast_len(min(2 * (nx - 1), nx - 1 + reach_x))
        lam, ratio, error = _circulant_plan(rho, nz, nx, dz, dx, mz, mx)
        tail = float(rho(np.array(min(reach_z * dz, reach_x * dx)))[()])
        if _accept(lam, ratio, error):
            return circulant(lam, ratio, error + tail, 0.0, "circulant")

    base_z, base_x = 2 * (nz - 1), 2 * (nx - 1)
    growth = _GROWTH if kernel == "exponential" else _GROWTH[:1]
    for f in growth:
        mz, mx = sfft.next_fast_len(math.ceil(f * base_z)), sfft.next_fast_len(math.ceil(f * base_x))
        lam, ratio, error = _circulant_plan(rho, nz, nx, dz, dx, mz, mx)
        if _accept(lam, ratio, error):
            return circulant(lam, ratio, error, 0.0, "circulant")

    if kernel == "squared-exponential":
        # pivoted Cholesky down to round-off (no LAPACK: its threads cost seconds on a busy machine)
        az, ez = _low_rank_factor(rho(np.abs(np.subtract.outer(np.arange(nz), np.arange(nz))) * dz), _KRON_BUDGET)
        ax, ex = _low_rank_factor(rho(np.abs(np.subtract.outer(np.arange(nx), np.arange(nx))) * dx), _KRON_BUDGET)
        # Cz (x) Cx - Az Az^T (x) Ax Ax^T = Rz (x) Cx + Az Az^T (x) Rx; |Cx|, |Az Az^T| <= 1 entrywise
        plan_k = _Kronecker(az, ax.T.copy())
        shape = (az.shape[1], ax.shape[1])
        return plan_k, Embedding("kronecker", shape, 0.0, ez + ex, 0.0, shape[0] * shape[1])

    # exponential, long correlation: cut-off embedding with a shared constant
    D = math.hypot((nx - 1) * dx, (nz - 1) * dz)
    rho_d = math.exp(-D / length)
    for factor in _CUTOFF_RADII:
        R = factor * D
        kappa = 2.0 / (R - D) + 1.0 / D
        shift = rho_d * (1.0 - 1.0 / (length * kappa))
        if shift < 0:
            continue
        b = (rho_d - shift) * D / (R - D) ** 2
        mz = sfft.next_fast_len(max(base_z, math.ceil(2 * R / dz)))
        mx = sfft.next_fast_len(max(base_x, math.ceil(2 * R / dx)))
        if mz * mx > _MAX_EMBEDDING:
            break

        def psi(r: np.ndarray, R: float = R, b: float = b, shift: float = shift) -> np.ndarray:
            tail = b * (R - r) ** 2 / np.maximum(r, D)
            return np.where(r <= D, rho(r) - shift, np.where(r < R, tail, 0.0))

        lam, ratio, error = _circulant_plan(psi, nz, nx, dz, dx, mz, mx)
        if _accept(lam, ratio, error):
            return circulant(lam, ratio, error, shift, "cutoff-circulant")
    raise InvalidParameterError(
        "correlation_m",
        f"no exact embedding found for the {kernel} kernel with l = {length:g} m on a {nz} x {nx} grid",
    )


# -- field_tolerance > 0 (spec section 11 amendment): the cheapest plan whose covariance error is within it --
#: Part of the tolerance a smaller periodic grid may spend on the lags that wrap around.
_WRAP_SHARE = 0.25
#: Part of the tolerance that the negative eigenvalues of an embedding (clipped to 0) may take.
_NEGATIVE_SHARE = 0.5
#: Rough CPU cost per sample (ns) of a normal, and per periodic point and log2 of an FFT (``_cost``);
#: of placing a kept frequency into the zeroed grid (sparse layouts), per unit.
_NS_NORMAL, _NS_FFT, _NS_MULTIPLY_ADD, _NS_SCATTER = 12.0, 0.62, 0.2, 10.0
#: Factor on the FFT cost in single precision, and ns per complex multiply-add of the ``dft`` layout (single).
_SINGLE_FFT, _NS_DFT = 0.6, 0.18
#: ns per cell of splitting a circulant's complex result into two fields.
_NS_COPY = 0.2
#: Part of the tolerance reserved for the rounding of single-precision transforms (used only when it covers it).
_SINGLE_SHARE = 0.1
#: Unit round-off of single precision.
_SINGLE_U = 2.0**-24


def _cost(plan: _Plan) -> float:
    """Rough CPU nanoseconds per sample of drawing a plan's fields (to choose between valid plans)."""
    if isinstance(plan, _Independent):
        return _NS_NORMAL * plan.nz * plan.nx
    if isinstance(plan, _Kronecker):
        (nz, rz), (rx, nx) = (int(n) for n in plan.az.shape), (int(n) for n in plan.ax_t.shape)
        return _NS_NORMAL * rz * rx + _NS_MULTIPLY_ADD * (nz * rz * rx + nz * nx * rx)
    if isinstance(plan, _Split):  # both parts, and adding them (a pass over the cells)
        return _cost(plan.short) + _cost(plan.long) - _NS_COPY * plan.short.nz * plan.short.nx
    mz, mx = plan.shape
    dft = 0.0
    if plan.layout == "matmul":
        fft = plan.kz.size * mx * math.log2(mx)
        dft = _NS_CMAC * plan.nz * plan.kz.size * plan.nx / 2  # real products: half a complex one's work
    elif plan.layout == "dft":
        fft = plan.kz.size * mx * math.log2(mx)
        dft = _NS_DFT * plan.nz * plan.kz.size * plan.nx
    elif plan.layout == "rows":
        fft = plan.kz.size * mx * math.log2(mx) + mz * plan.nx * math.log2(mz)
    else:
        fft = mz * mx * math.log2(mz * mx)
    fft *= _SINGLE_FFT if plan.single else 1.0
    scatter = 0.0 if plan.layout == "dense" else _NS_SCATTER * plan.scale.size
    # and writing the real and imaginary parts out as two double-precision fields
    return _NS_NORMAL * plan.numbers_per_unit / 2 + (_NS_FFT * fft + scatter + dft) / 2 + _NS_COPY * plan.nz * plan.nx


def _single_rounding(plan: _Circulant) -> float:
    """Bound on any covariance entry's error from computing ``plan``'s fields in single precision.

    With ``e`` the rounding error of a field value and ``E g^2 = 1``, a covariance entry moves by
    ``|E[e_i g_j] + E[g_i e_j] + E[e_i e_j]| <= 2 eps + eps^2`` (Cauchy-Schwarz), ``eps`` the rms of ``e``.
    ``eps`` is taken as ``8 u (log2 M + 2 + kz)`` (``u = 2^-24``): an FFT of ``M`` points rounds by at
    most about ``6 u log2 M`` relative to the field's norm (Higham, *Accuracy and Stability of Numerical
    Algorithms*, theorem 24.2), the noise and the result are rounded once each, and a ``dft`` pass sums
    ``kz`` products per value (its ``kz`` term only for that layout). The tests compare the single with the
    double precision fields of the same normals on the paper grid: the rms error per cell stays well within it.
    """
    mz, mx = plan.shape
    terms = math.log2(mz * mx) + 2.0 + (plan.kz.size if plan.layout == "dft" else 0.0)
    eps = 8.0 * _SINGLE_U * terms
    return 2.0 * eps + eps * eps


def _single_variant(plan: _Circulant, reserve: float) -> tuple[_Circulant, float] | None:
    """``plan`` in single precision (``dft`` layout when cheaper) and its rounding bound, if within ``reserve``."""
    options = [replace(plan, single=True)]
    if plan.layout == "rows" and COMPILED:
        z = np.arange(plan.nz)[:, None] * plan.kz[None, :] % plan.shape[0]  # exact integer phases
        dft_z = np.exp((-2j * math.pi / plan.shape[0]) * z).astype(np.complex64)
        options.append(replace(plan, single=True, layout="dft", dft_z=dft_z))
    fits = [(o, _single_rounding(o)) for o in options if _single_rounding(o) <= reserve]
    return min(fits, key=lambda f: _cost(f[0])) if fits else None


def _symmetric_plan(
    rho: Callable[[np.ndarray], np.ndarray], nz: int, nx: int, dz: float, dx: float, mz: int, mx: int
) -> tuple[np.ndarray, float, float]:
    """:func:`_circulant_plan` with ``rho`` evaluated on one quadrant of minimum-image lags only (then mirrored)."""
    qz, qx = mz // 2 + 1, mx // 2 + 1
    quadrant = rho(np.hypot((np.arange(qz) * dz)[:, None], (np.arange(qx) * dx)[None, :]))
    iz, ix = np.minimum(np.arange(mz), mz - np.arange(mz)), np.minimum(np.arange(mx), mx - np.arange(mx))
    # a real even function: a real spectrum with lambda(kz, kx) = lambda(-kz, -kx); half of it by a real FFT
    half = sfft.rfft2(quadrant[iz[:, None], ix[None, :]], workers=1).real
    lam = np.empty((mz, mx))
    lam[:, :qx] = half
    rest = np.arange(qx, mx)
    lam[:, qx:] = half[((-np.arange(mz)) % mz)[:, None], (mx - rest)[None, :]]
    ratio = float(lam.min() / lam.max())
    error = float(-lam[lam < 0].sum() / lam.size)
    return lam, ratio, error


def _drop_smallest(
    lam: np.ndarray, shift: float, nz: int, nx: int, budget: float, *, dense: bool = False
) -> tuple[_Circulant, float]:
    """Circulant plan of the eigenvalues ``lam`` (negatives clipped) without the smallest ones summing to ``<= budget``.

    Frequencies ``k`` and ``-k`` are kept or dropped together (their eigenvalues are equal): the
    real and imaginary parts of the FFT, two samples of one unit, then stay independent.
    Returns the plan and the bound its dropped eigenvalues add to any covariance entry (their sum over ``M``).
    ``dense``: drop nothing (every frequency gets noise; no scattering into a zeroed grid).
    """
    m = lam.size
    mz, mx = lam.shape
    flat = np.clip(lam, 0.0, None).ravel()
    index = np.arange(m)
    rz, rx = np.divmod(index, mx)
    partner = ((-rz) % mz) * mx + (-rx) % mx
    orbit = np.flatnonzero(index <= partner)  # one frequency of each pair {k, -k}
    value = flat[orbit] + np.where(partner[orbit] != orbit, flat[partner[orbit]], 0.0)
    ascending = np.sort(value)
    # drop every pair below the first value whose running sum passes the budget (at least the largest stays)
    first_kept = min(int(np.searchsorted(np.cumsum(ascending), budget, side="right")), ascending.size - 1)
    gone = orbit[value < ascending[first_kept]]
    keep_mask = np.ones(m, dtype=bool)
    if not dense:
        keep_mask[gone] = False
        keep_mask[partner[gone]] = False
    keep = np.flatnonzero(keep_mask)
    rows, cols = np.divmod(keep, mx)
    kz, row_of = np.unique(rows, return_inverse=True)
    layout = "dense" if keep.size == m else "rows" if 2 * kz.size <= mz else "scatter"
    plan = _Circulant(np.sqrt(flat[keep] / m), rows, cols, kz, row_of, (mz, mx), shift, nz, nx, layout)
    return plan, float(flat[~keep_mask].sum()) / m


def _low_rank_factor(c: np.ndarray, budget: float) -> tuple[np.ndarray, float]:
    """``A`` with ``A A^T = c - R``: pivoted Cholesky of ``c``, stopped once ``R``'s diagonal is ``<= budget``.

    ``R`` is the Schur complement of the chosen pivots (positive semi-definite), so every
    entry of ``R`` is at most its largest diagonal entry, which is returned with ``A``. A few
    matrix-vector products per column (no LAPACK call whose threads would contend with the
    sampler's on a busy machine).
    """
    n = c.shape[0]
    d = np.diag(c).astype(float)
    a = np.zeros((n, n))
    k = 0
    while k < n and float(d.max()) > budget:
        j = int(np.argmax(d))
        column = (c[:, j] - a[:, :k] @ a[j, :k]) / math.sqrt(d[j])
        a[:, k] = column
        d -= column * column
        d[j] = 0.0
        k += 1
    return a[:, :k].copy(), max(float(d.max()), 0.0)


def _steps_below(rho: Callable[[np.ndarray], np.ndarray], step: float, level: float) -> int:
    """Smallest whole number of steps ``r`` with ``rho(r step) <= level`` (``rho`` decreasing), capped at 2^40."""
    hi = 1
    while float(rho(np.array(hi * step))[()]) > level:
        hi *= 2
        if hi > 1 << 40:
            return hi
    lo = hi // 2
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if float(rho(np.array(mid * step))[()]) > level:
            lo = mid
        else:
            hi = mid
    return hi


# -- the exponential kernel as a short-range plus a smooth long-range part (field_tolerance > 0 only) --
#: Width ``s`` of the split (:func:`_exponential_split`), in steps of the grid (the larger of ``dz``, ``dx``).
_SPLIT_WIDTH = 10.0
#: The split is tried when the cheapest other plan costs more (:func:`_cost`) than this many normals per cell.
_SPLIT_ABOVE = 1.5
#: Part of the tolerance at which a part's periodic grid may stop (the lags that wrap around are measured).
_SPLIT_WRAP = 0.15
#: Part of the tolerance that a part's clipped negative eigenvalues may take (else a larger or cut-off grid).
_SPLIT_NEGATIVE = 0.3
#: The split is tried up to this many times the largest distance between two cells (0.9 m on the paper grid;
#: beyond, the cut-off embedding drops nearly every frequency and costs less: 0.73 against 0.89 ms a sample at
#: 1 m, measured; at 0.18-0.7 m the split costs 1.0-1.3 ms, the cut-off grid 1.6-3.7 ms).
_SPLIT_LONGEST = 25.0
#: Smallest tolerance for which the split is tried (its single-precision rounding alone is about 1e-5 to 1e-4).
_SPLIT_MIN_TOLERANCE = 1e-4
#: ``r / width`` beyond which the short part is taken as 0 (:func:`_exponential_split`; below 1e-30 there).
_SPLIT_REACH = 8.5
#: Unused part of the tolerance below which the split drops no more (else it tries a larger budget).
_SPLIT_SLACK = 0.03
#: Part of the tolerance spent on dropping whole rows of the long part's spectrum (the least weighted ones).
_SPLIT_ROWS = 0.03
#: ns per complex multiply-add of the ``matmul`` layout (BLAS, single precision), for :func:`_cost`.
_NS_CMAC = 0.12
#: Allowance for the round-off of computing the measured covariance error (double-precision FFTs of ``lambda``).
_MEASURE_ROUNDOFF = 1e-12


def _exponential_split(
    length: float, width: float
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """``exp(-r / l) = short(r) + long(r)``, both positive-definite mixtures of squared exponentials (any dimension).

    ``exp(-r / l) = int_0^inf exp(-t r^2) w(t) dt`` with ``w(t) = t^(-3/2) exp(-1 / (4 l^2 t)) / (2 l sqrt(pi))``
    (``exp(-a sqrt(s))`` is the Laplace transform of the Levy density). The components narrower than
    ``width`` (``t >= 1 / width^2``) make ``short``, in closed form (``b = width / (2 l)``, ``x = r / width``)::

        short(r) = exp(-r / l) erfc(x - b) / 2 - exp(-b^2 - x^2) erfcx(x + b) / 2
                 = exp(-b^2 - x^2) (erfcx(x - b) - erfcx(x + b)) / 2          (x >= b, no overflow)

    the others ``long = exp(-r / l) - short``: smooth (its spectrum falls like a Gaussian's) and
    long-range. ``short`` falls like ``exp(-x^2)``, so a periodic grid a few ``width`` larger than
    the cells embeds it; ``short(0) = erf(b)`` is its variance.
    """
    b = width / (2.0 * length)

    def short(r_m: np.ndarray) -> np.ndarray:
        r = np.asarray(r_m, dtype=float)
        x = r / width
        out = np.zeros(r.shape)
        inside = x < _SPLIT_REACH  # beyond, short < exp(-x^2) < 1e-30: zero in double precision against rho
        x, r = x[inside], r[inside]
        tail = np.exp(-b * b - x * x)
        far = 0.5 * tail * (erfcx(np.maximum(x - b, 0.0)) - erfcx(x + b))
        near = 0.5 * np.exp(-r / length) * erfc(x - b) - 0.5 * tail * erfcx(x + b)
        out[inside] = np.where(x >= b, far, near)
        return out

    def long(r_m: np.ndarray) -> np.ndarray:
        return np.asarray(correlation("exponential", r_m, length) - short(r_m))

    return short, long


def _pairs(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Clipped ``lambda / M`` (flat), each frequency's partner ``-k``, one frequency of each pair, the pairs' values."""
    m = lam.size
    mz, mx = lam.shape
    flat = np.clip(lam, 0.0, None).ravel() / m
    index = np.arange(m)
    rz, rx = np.divmod(index, mx)
    partner = ((-rz) % mz) * mx + (-rx) % mx
    orbit = np.flatnonzero(index <= partner)
    value = flat[orbit] + np.where(partner[orbit] != orbit, flat[partner[orbit]], 0.0)
    return flat, partner, orbit, value


def _part_plan(
    lam: np.ndarray,
    pairs: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    threshold: float,
    shift: float,
    nz: int,
    nx: int,
    matmul: bool,
    row_budget: float = 0.0,
) -> _Circulant:
    """Single-precision circulant plan of ``lam`` without the pairs of frequencies valued below ``threshold``."""
    flat, partner, orbit, value = pairs
    mz, mx = lam.shape
    keep_mask = np.ones(lam.size, dtype=bool)
    gone = orbit[value < threshold]
    keep_mask[gone] = False
    keep_mask[partner[gone]] = False
    if row_budget > 0:
        # whole pairs of rows {kz, -kz} with the least kept weight, while it sums to at most row_budget: each
        # row of the long part costs a row of the DFT along z (nz x nx products), far more than its normals
        mass = np.bincount(np.flatnonzero(keep_mask) // mx, weights=flat[keep_mask], minlength=mz)
        k = np.arange(mz)
        lead = np.flatnonzero((k <= (-k) % mz) & (mass > 0))
        pair_mass = mass[lead] + np.where((-lead) % mz != lead, mass[(-lead) % mz], 0.0)
        order = np.argsort(pair_mass, kind="stable")
        drop = lead[order[: int(np.searchsorted(np.cumsum(pair_mass[order]), row_budget, side="right"))]]
        drop = drop[: max(0, lead.size - 1)]  # at least one pair of rows stays
        grid_mask = keep_mask.reshape(mz, mx)
        grid_mask[drop] = False
        grid_mask[(-drop) % mz] = False
    keep = np.flatnonzero(keep_mask)
    rows, cols = np.divmod(keep, mx)
    kz, row_of = np.unique(rows, return_inverse=True)
    if matmul:
        cs, pairs_z = _dft_pairs(kz, mz, nz, np.float32)
        scale = np.sqrt(flat[keep])
        return _Circulant(scale, rows, cols, kz, row_of, (mz, mx), shift, nz, nx, "matmul", True, cs, pairs_z)
    layout = "dense" if keep.size == lam.size else "rows" if 2 * kz.size <= mz else "scatter"
    return _Circulant(np.sqrt(flat[keep]), rows, cols, kz, row_of, (mz, mx), shift, nz, nx, layout, True)


def _lag_covariance(plan: _Circulant, nz: int, nx: int) -> np.ndarray:
    """Covariance of ``plan``'s field at every lag ``(i, j)`` between two cells, ``0 <= i < nz``, ``|j| < nx``.

    ``Re ifft2`` of the kept ``lambda`` (the drawn field's covariance on its periodic grid, exactly) plus the shift.
    """
    mz, mx = plan.shape
    # only the rows of the spectrum that hold a kept frequency, and only the needed lags of each axis
    power = np.zeros((plan.kz.size, mx))
    power[plan.row_of, plan.cols] = plan.scale.astype(float) ** 2 * (mz * mx)
    j = np.arange(-(nx - 1), nx) % mx
    rows = sfft.ifft(power, axis=1, workers=1)[:, j]
    full = np.zeros((mz, j.size), dtype=complex)
    full[plan.kz] = rows
    cov = sfft.ifft(full, axis=0, workers=1)[:nz].real
    return np.asarray(cov + plan.shift)


def _split_rounding(plan: _Split) -> float:
    """Bound on any covariance entry's error from drawing ``plan`` in single precision (as :func:`_single_rounding`).

    ``eps`` of each part (``8 u (log2 M + 2)`` for the short part's FFTs, ``8 u (log2 mx + 3 + kz)`` for the
    long part's FFT along ``x``, the sums and differences of its rows ``kz`` and ``-kz`` and the sums of
    ``kz`` products along ``z``), each relative to a unit-variance field (both parts' variances are below 1),
    plus ``8 u`` for adding the two: ``2 eps + eps^2``.
    """
    s, g = plan.short, plan.long
    eps = 8.0 * _SINGLE_U * (math.log2(s.shape[0] * s.shape[1]) + 2.0)
    eps += 8.0 * _SINGLE_U * (math.log2(g.shape[1]) + 3.0 + g.kz.size) + 8.0 * _SINGLE_U
    return 2.0 * eps + eps * eps


def _cutoff_function(
    rho: Callable[[np.ndarray], np.ndarray], D: float, R: float
) -> tuple[Callable[[np.ndarray], np.ndarray], float] | None:
    """Cut-off embedding of a decreasing ``rho``: ``rho(r) - c`` up to ``D``, ``b (R - r)^2 / r`` to 0 at ``R``.

    Value and slope continuous at ``D`` (the slope by a central difference: it only shapes the function beyond
    ``D``, which no two cells are apart; the eigenvalues decide). None when ``c`` would be negative.
    """
    f, h = float(rho(np.array(D))[()]), 1e-5 * D
    slope = float((rho(np.array(D + h)) - rho(np.array(D - h)))[()]) / (2.0 * h)
    kappa = 2.0 / (R - D) + 1.0 / D
    shift = f + slope / kappa
    if shift < 0:
        return None
    b = (f - shift) * D / (R - D) ** 2

    def psi(r: np.ndarray) -> np.ndarray:
        return np.asarray(np.where(r <= D, rho(r) - shift, np.where(r < R, b * (R - r) ** 2 / np.maximum(r, D), 0.0)))

    return psi, shift


def _split_plan(params: ModelParams, length: float, limit: float) -> tuple[_Split, float] | None:
    """The exponential kernel as two independent fields, ``short`` and ``long`` (:func:`_exponential_split`).

    ``short`` on a periodic grid of ``n - 1 + reach`` points per axis (``reach``: where it falls to
    ``_SPLIT_WRAP`` of the tolerance), ``long`` on the same kind of grid when its clipped negative
    eigenvalues stay within ``_SPLIT_NEGATIVE`` of it, else on the cut-off embedding's grid. The smallest
    pairs of eigenvalues of both are dropped together, as many as the budget allows, and the bound is
    *measured*: the largest difference, over every lag between two cells, between ``rho`` and the two
    kept spectra's covariance (``Re ifft2``, :func:`_lag_covariance`; the drawn fields' covariance exactly),
    plus the single-precision rounding (:func:`_split_rounding`) and the round-off of that measurement.
    Returns the plan and its bound (at most ``limit``), or None.
    """
    nz, nx, dz, dx = params.nz, params.nx, params.dz_m, params.dx_m
    width = _SPLIT_WIDTH * max(dz, dx)
    D = math.hypot((nx - 1) * dx, (nz - 1) * dz)
    if width >= length or length > _SPLIT_LONGEST * D:  # nearly all of rho short-range, or nearly constant
        return None
    short, long = _exponential_split(length, width)
    spectra: list[tuple[np.ndarray, float]] = []
    for part in (short, long):
        level = _SPLIT_WRAP * limit
        mz = sfft.next_fast_len(min(2 * (nz - 1), nz - 1 + _steps_below(part, dz, level)))
        mx = sfft.next_fast_len(min(2 * (nx - 1), nx - 1 + _steps_below(part, dx, level)))
        lam, _, negative = _symmetric_plan(part, nz, nx, dz, dx, mz, mx)
        shift = 0.0
        if part is long and negative > _SPLIT_NEGATIVE * limit:
            for factor in _CUTOFF_RADII:
                cut = _cutoff_function(long, D, factor * D)
                cz = sfft.next_fast_len(max(2 * (nz - 1), math.ceil(2 * factor * D / dz)))
                cx = sfft.next_fast_len(max(2 * (nx - 1), math.ceil(2 * factor * D / dx)))
                if cut is None or cz * cx > _MAX_EMBEDDING:
                    continue
                lam, _, negative = _symmetric_plan(cut[0], nz, nx, dz, dx, cz, cx)
                shift = cut[1]
                if negative <= _SPLIT_NEGATIVE * limit:
                    break
            else:
                return None
        elif negative > _SPLIT_NEGATIVE * limit:
            return None
        spectra.append((lam, shift))
    pairs = [_pairs(lam) for lam, _ in spectra]
    ascending = np.sort(np.concatenate([p[3] for p in pairs]))
    running = np.cumsum(ascending)
    i, j = np.arange(nz)[:, None], np.arange(-(nx - 1), nx)[None, :]
    target = correlation("exponential", np.hypot(i * dz, j * dx), length)
    rows = _SPLIT_ROWS * limit
    budget = limit - rows
    best: tuple[_Split, float] | None = None
    for _ in range(4):
        # drop every pair (of both parts) below the first value whose running sum passes the budget
        first_kept = min(int(np.searchsorted(running, budget, side="right")), ascending.size - 1)
        threshold = float(ascending[first_kept])
        short_plan = _part_plan(spectra[0][0], pairs[0], threshold, 0.0, nz, nx, False)
        long_plan = _part_plan(spectra[1][0], pairs[1], threshold, spectra[1][1], nz, nx, True, rows)
        plan = _Split(short_plan, long_plan)
        cov = _lag_covariance(short_plan, nz, nx) + _lag_covariance(long_plan, nz, nx)
        bound = float(np.abs(cov - target).max()) + _MEASURE_ROUNDOFF + _split_rounding(plan)
        if bound <= limit:
            if best is not None and _cost(best[0]) <= _cost(plan):
                return best
            best = (plan, bound)
            if bound >= (1.0 - _SPLIT_SLACK) * limit:
                return best
            budget += 0.9 * (limit - bound)  # the measured error leaves room: drop more
        elif best is not None:
            return best
        else:
            budget -= (bound - limit) + 0.05 * limit
            if budget <= 0:
                return None
    return best


def _tolerant_plan(params: ModelParams, kernel: str, length: float, tolerance: float) -> tuple[_Plan, Embedding]:
    """The cheapest plan (by :func:`_cost`) whose bound on every covariance entry's error is at most ``tolerance``.

    Candidates, each with its bound (the sum of its parts, all computed):

    - independent cells, when ``rho`` between the nearest two cells is at most ``tolerance``
      (the bound: that correlation);
    - circulant embedding on a periodic grid of ``n - 1 + reach`` points per axis (at most
      ``2 (n - 1)``), ``reach`` the steps at which ``rho`` falls to ``tolerance / 4`` (every lag
      that wraps around moves by at most ``rho(reach)``), accepted when that and the clipped
      negative eigenvalues (their sum over ``M``) take at most half the tolerance;
    - for the exponential kernel, the cut-off embedding of the exact method (first radius whose
      negative eigenvalues take at most half the tolerance);
    - for the squared exponential, the Kronecker product of low-rank factors of ``C_z`` and
      ``C_x`` (pivoted Cholesky: each factor's remainder is positive semi-definite with diagonal
      entries of at most ``tolerance / 2``, so the bound is the sum of their largest);
    - for the exponential, when the others cost more than 1.5 normals a cell, the sum of a
      short-range and a smooth long-range field (:func:`_split_plan`; its bound measured at every lag).

    In the circulant ones the smallest eigenvalues are then dropped while their sum over ``M`` keeps
    the bound within ``tolerance`` (spec section 11 amendment).
    """
    nz, nx, dz, dx = params.nz, params.nx, params.dz_m, params.dx_m

    def rho(r: np.ndarray) -> np.ndarray:
        return correlation(kernel, r, length)

    # the bound is accumulated in floating point: keep a margin of round-off below the tolerance
    limit = tolerance * (1.0 - 1e-9)
    nearest = float(rho(np.array(min(dx, dz)))[()])
    if nearest <= limit:
        return _Independent(nz, nx), Embedding("independent", (nz, nx), 1.0, nearest, 0.0, nz * nx, tolerance)

    candidates: list[tuple[_Plan, Embedding]] = []

    def add_circulant(lam: np.ndarray, ratio: float, error: float, shift: float, method: str) -> None:
        if error > _NEGATIVE_SHARE * limit:
            return
        for dense in (False, True):  # dropping pays only when the scattering costs less than the normals saved
            plan, dropped = _drop_smallest(lam, shift, nz, nx, (limit - error) * lam.size, dense=dense)
            bound = error + dropped
            numbers = plan.numbers_per_unit // 2
            candidates.append((plan, Embedding(method, plan.shape, ratio, bound, shift, numbers, tolerance)))
            # single-precision transforms: a share of the tolerance for their rounding, the rest for dropping
            reserve = _SINGLE_SHARE * limit
            if error > limit - reserve:
                continue
            plan, dropped = _drop_smallest(lam, shift, nz, nx, (limit - reserve - error) * lam.size, dense=dense)
            single = _single_variant(plan, reserve)
            if single is not None:
                plan, rounding = single
                bound = error + dropped + rounding
                numbers = plan.numbers_per_unit // 2
                candidates.append((plan, Embedding(method, plan.shape, ratio, bound, shift, numbers, tolerance)))

    wrap_level = _WRAP_SHARE * limit
    reach_z, reach_x = _steps_below(rho, dz, wrap_level), _steps_below(rho, dx, wrap_level)
    mz = sfft.next_fast_len(min(2 * (nz - 1), nz - 1 + reach_z))
    mx = sfft.next_fast_len(min(2 * (nx - 1), nx - 1 + reach_x))
    lam, ratio, negative = _symmetric_plan(rho, nz, nx, dz, dx, mz, mx)
    wraps = mz < 2 * (nz - 1) or mx < 2 * (nx - 1)
    wrap = float(rho(np.array(min(reach_z * dz, reach_x * dx)))[()]) if wraps else 0.0
    add_circulant(lam, ratio, negative + wrap, 0.0, "circulant")

    # the exponential's split (before the cut-off embedding, which it replaces when it exists: at 10-700 mm
    # on the paper grid the cut-off grid draws 6 520-571 537 normals a sample, the split 2 800-66 000)
    if kernel == "exponential":
        cells = nz * nx
        cheapest = min((_cost(c[0]) for c in candidates if c[1].covariance_error <= tolerance), default=math.inf)
        if cheapest > _SPLIT_ABOVE * cells * _NS_NORMAL and limit >= _SPLIT_MIN_TOLERANCE:
            split = _split_plan(params, length, limit)
            if split is not None:
                plan_s, bound = split
                shape = plan_s.short.shape
                numbers = plan_s.numbers_per_unit // 2
                candidates.append(
                    (plan_s, Embedding("split-circulant", shape, 0.0, bound, plan_s.long.shift, numbers, tolerance))
                )
    if kernel == "squared-exponential":
        lags_z = np.abs(np.subtract.outer(np.arange(nz), np.arange(nz))) * dz
        lags_x = np.abs(np.subtract.outer(np.arange(nx), np.arange(nx))) * dx
        az, ez = _low_rank_factor(rho(lags_z), limit / 2)
        ax, ex = _low_rank_factor(rho(lags_x), limit / 2)
        # Cz (x) Cx - Az Az^T (x) Ax Ax^T = Rz (x) Cx + Az Az^T (x) Rx; |Cx|, |Az Az^T| <= 1 entrywise
        plan_k = _Kronecker(az, ax.T.copy())
        shape = (az.shape[1], ax.shape[1])
        candidates.append((plan_k, Embedding("kronecker", shape, 0.0, ez + ex, 0.0, shape[0] * shape[1], tolerance)))
    elif not candidates:
        D = math.hypot((nx - 1) * dx, (nz - 1) * dz)
        rho_d = math.exp(-D / length)
        base_z, base_x = 2 * (nz - 1), 2 * (nx - 1)
        for factor in _CUTOFF_RADII:
            R = factor * D
            kappa = 2.0 / (R - D) + 1.0 / D
            shift = rho_d * (1.0 - 1.0 / (length * kappa))
            if shift < 0:
                continue
            b = (rho_d - shift) * D / (R - D) ** 2
            cz = sfft.next_fast_len(max(base_z, math.ceil(2 * R / dz)))
            cx = sfft.next_fast_len(max(base_x, math.ceil(2 * R / dx)))
            if cz * cx > _MAX_EMBEDDING:
                break

            def psi(r: np.ndarray, R: float = R, b: float = b, shift: float = shift) -> np.ndarray:
                tail = b * (R - r) ** 2 / np.maximum(r, D)
                return np.where(r <= D, rho(r) - shift, np.where(r < R, tail, 0.0))

            lam, ratio, negative = _symmetric_plan(psi, nz, nx, dz, dx, cz, cx)
            add_circulant(lam, ratio, negative, shift, "cutoff-circulant")
            if candidates:
                break
    candidates = [c for c in candidates if c[1].covariance_error <= tolerance]
    if not candidates:  # the exact plan (its bound: round-off, at most 1e-9), tagged with the tolerance below
        return _exact_plan(params, kernel, length)
    return min(candidates, key=lambda c: _cost(c[0]))


def _plan(params: ModelParams, kernel: str, length: float, tolerance: float = 0.0) -> tuple[_Plan, Embedding]:
    """The plan of a grid, kernel and length: exact for ``tolerance == 0``, else :func:`_tolerant_plan`."""
    if tolerance == 0.0:
        return _exact_plan(params, kernel, length)
    plan, embedding = _tolerant_plan(params, kernel, length, tolerance)
    return plan, replace(embedding, field_tolerance=tolerance)


class CorrelatedSampler:
    """Draws correlated random fields for a fixed grid, kernel, length and marginal.

    Parameters
    ----------
    params
        Model parameters (pad size, grid, ``E0``).
    sigma_pa
        Standard deviation of the cell modulus (Pa).
    kernel
        ``"exponential"`` or ``"squared-exponential"``.
    correlation_m
        Correlation length ``l`` (m).
    marginal
        ``"truncnormal"`` (default) or ``"lognormal"``.
    threads
        Threads that draw and transform samples (default: the machine's cores, at most 4);
        the fields do not depend on it.
    field_tolerance
        ``0`` (default): exact. Above 0 (and below 1): the sampler may drop the smallest
        eigenvalues of its embedding or factors, or use a smaller embedding, while its bound on
        the error of any covariance entry stays within it (spec section 11 amendment);
        :attr:`embedding` gives the bound (``covariance_error``).
    """

    def __init__(
        self,
        params: ModelParams,
        sigma_pa: float,
        kernel: str,
        correlation_m: float,
        marginal: str = "truncnormal",
        *,
        threads: int | None = None,
        field_tolerance: float = 0.0,
    ) -> None:
        sigma, length = validate_correlated(params, sigma_pa, kernel, correlation_m, marginal)
        self.field_tolerance = validate_field_tolerance(field_tolerance)
        self.threads = _DEFAULT_THREADS if threads is None else whole("threads", threads, minimum=1)
        self.params = params
        self.sigma_pa = sigma
        self.kernel = kernel
        self.correlation_m = length
        self.marginal = marginal
        self._plan, self.embedding = _plan(params, kernel, length, self.field_tolerance)
        # independent cells, truncated normal: draw the truncated normals themselves (rejection)
        self._redraws = self.embedding.method == "independent" and marginal == "truncnormal"
        e0 = params.young_modulus_pa
        s2 = math.log1p((sigma / e0) ** 2)
        self._log_s = math.sqrt(s2)
        self._log_m = math.log(e0) - s2 / 2

    # -- Gaussian field ---------------------------------------------------------------------
    def gaussian(self, seed: int, start: int, stop: int) -> np.ndarray:
        """Standard Gaussian fields ``g`` of samples ``start <= i < stop`` of stream ``seed``, ``(m, nz, nx)``."""
        p = self.params
        out = np.empty((stop - start, p.nz, p.nx))

        def keep(first: int, g: np.ndarray) -> None:
            if self._redraws:  # truncated normals t drawn directly: g = Phi^-1(F(t))
                g = _inverse_truncated_unit(g)
            out[first - start : first - start + g.shape[0]] = g

        self._each_batch(seed, start, stop, keep)
        return out

    def _each_batch(
        self,
        seed: int,
        start: int,
        stop: int,
        consume: Callable[[int, np.ndarray], None],
        threads: Threads | None = None,
    ) -> None:
        """Call ``consume(first sample, fields)`` on sub-batches of fields covering samples ``start..stop``.

        Every unit draws from its own generator (:func:`unit_generator`), so the units are
        split between threads in contiguous parts (on ``threads``, a study's, when given; else
        on a pool of :attr:`threads` made for the call); ``consume`` is called from those
        threads, on disjoint ranges, and may overwrite the fields (a scratch buffer).
        """
        if stop <= start:
            return
        plan = self._plan
        spu, npu = plan.samples_per_unit, plan.numbers_per_unit
        u_lo, u_hi = start // spu, -(-stop // spu)
        per_draw = max(1, _SUB_BATCH_NUMBERS // npu)

        def work(a: int, b: int) -> None:
            buffer = np.empty((min(per_draw, b - a), npu))
            for u0 in range(a, b, buffer.shape[0]):
                u1 = min(b, u0 + buffer.shape[0])
                w = buffer[: u1 - u0]
                for k in range(u1 - u0):
                    rng = unit_generator(seed, u0 + k)
                    rng.standard_normal(out=w[k])
                    if self._redraws:
                        _redraw_beyond_truncation(rng, w[k])
                g = plan.fields(w)
                s0 = u0 * spu
                lo, hi = max(s0, start), min(u1 * spu, stop)
                consume(lo, g[lo - s0 : hi - s0])

        def run(on: Threads | None) -> None:
            if on is None:
                work(u_lo, u_hi)
            else:
                on.map(lambda a, b: work(u_lo + a, u_lo + b), u_hi - u_lo, minimum=1)

        if threads is not None or self.threads == 1 or u_hi - u_lo == 1:
            run(threads)
            return
        with study_threads(self.threads) as own:
            run(own)

    # -- marginal ---------------------------------------------------------------------------
    def modulus(self, g: np.ndarray) -> np.ndarray:
        """Cell moduli ``E = T(g)`` (Pa) of Gaussian fields ``g`` (overwrites ``g``)."""
        if self.marginal == "lognormal":
            g *= self._log_s
            g += self._log_m
            moduli: np.ndarray = np.exp(g, out=g)
            return moduli
        t = self._truncated_unit(g)
        t *= self.sigma_pa
        t += self.params.young_modulus_pa
        return t

    def _moduli_of_draws(self, g: np.ndarray) -> np.ndarray:
        """Cell moduli (Pa) of the drawn fields (overwrites ``g``): ``T(g)``, or ``E0 + sigma t`` of drawn ``t``."""
        if not self._redraws:
            return self.modulus(g)
        g *= self.sigma_pa
        g += self.params.young_modulus_pa
        return g

    @staticmethod
    def _truncated_unit(g: np.ndarray) -> np.ndarray:
        """``F^-1(Phi(g))`` in place (:func:`truncated_unit`)."""
        return truncated_unit(g)

    # -- samples ----------------------------------------------------------------------------
    def cells(self, seed: int, start: int, stop: int) -> np.ndarray:
        """Cell moduli ``(m, nz, nx)`` (Pa) of samples ``start <= i < stop`` (``T`` of :meth:`gaussian`)."""
        p = self.params
        out = np.empty((stop - start, p.nz, p.nx))

        def moduli(first: int, g: np.ndarray) -> None:
            out[first - start : first - start + g.shape[0]] = self._moduli_of_draws(g)

        self._each_batch(seed, start, stop, moduli)
        return out

    def columns(self, seed: int, start: int, stop: int, *, threads: Threads | None = None) -> np.ndarray:
        """Column stiffness ``(m, nx)`` (N/m) of samples ``start <= i < stop`` (the fields of :meth:`cells`).

        ``threads``: a study's threads to draw on (else a pool of :attr:`threads` for the call).
        """
        p = self.params
        out = np.empty((stop - start, p.nx))
        factor = p.dx_m * p.dz_m / p.pad_thickness_m

        def column_sums(first: int, g: np.ndarray) -> None:
            i = first - start
            if self.marginal == "truncnormal":  # sum_i (E0 + sigma t_i) = nz E0 + sigma sum_i t_i
                t = (g if self._redraws else self._truncated_unit(g)).sum(axis=1)
                out[i : i + g.shape[0]] = (p.nz * p.young_modulus_pa + self.sigma_pa * t) * factor
            else:
                out[i : i + g.shape[0]] = self.modulus(g).sum(axis=1) * factor

        self._each_batch(seed, start, stop, column_sums, threads)
        return out
