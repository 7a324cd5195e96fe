"""Random and user-supplied stiffness fields (spec section 5).

Square patches of edge ``s`` tile the friction surface from the leading-edge
corner; each patch draws ``E ~ N(E0, sigma^2)`` truncated to ``E0 +- 3 sigma``;
a cell's modulus is the area-weighted mean of the patches over it.

Drawing is organised by *groups* of patches. Along each axis the patches that
lie inside one cell form one group, and a patch that straddles cells forms a
group of its own, so that a cell value is a weighted sum of independent group
sums ``G = sum_(p,q in group) lx_p lz_q E_pq`` (Pa m^2). A group whose effective
count ``(sum w)^2 / sum w^2`` is at least 16 is drawn as one normal with the
exact mean and variance (``v = Var(Z | |Z| <= 3)``); a smaller group is drawn
patch by patch. For column stiffnesses (all that the statics and the modes
need) the ``z`` axis is one group, which keeps a 1000-sample draw to a few
hundred numbers per sample for any patch size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.special import ndtr

from ._checks import real
from .errors import FieldShapeError, FieldValueError, InvalidParameterError
from .params import ModelParams

__all__ = [
    "AGGREGATE_MIN_COUNT",
    "TRUNCATED_VARIANCE",
    "TRUNCATION",
    "PatchSampler",
    "column_stiffness",
    "homogeneous_field",
    "sample_cell_modulus",
    "sample_column_stiffness",
    "truncated_normal_pdf",
    "validate_field",
    "validate_random_field",
]

TRUNCATION = 3.0
_PHI_LO = float(ndtr(-TRUNCATION))
_PHI_SPAN = float(ndtr(TRUNCATION) - ndtr(-TRUNCATION))
#: ``Var(Z | |Z| <= 3)`` for a standard normal ``Z`` (= 0.97333).
TRUNCATED_VARIANCE = float(1.0 - 2 * TRUNCATION * math.exp(-(TRUNCATION**2) / 2) / math.sqrt(2 * math.pi) / _PHI_SPAN)
#: Smallest effective count of a group drawn as one normal (spec section 5).
AGGREGATE_MIN_COUNT = 16.0
_MAX_PATCHES_PER_AXIS = 2_000_000
_SNAP = 1e-9


def truncated_normal_pdf(e_pa: np.ndarray, mean_pa: float, sigma_pa: float) -> np.ndarray:
    """Density of ``N(mean, sigma^2)`` truncated to ``mean +- 3 sigma`` (1/Pa)."""
    z = (np.asarray(e_pa, dtype=float) - mean_pa) / sigma_pa
    pdf = np.exp(-0.5 * z**2) / (math.sqrt(2 * math.pi) * sigma_pa * _PHI_SPAN)
    return np.where(np.abs(z) <= TRUNCATION, pdf, 0.0)


def homogeneous_field(params: ModelParams) -> np.ndarray:
    """``(nz, nx)`` cell moduli all equal to ``E0`` (Pa)."""
    return np.full((params.nz, params.nx), params.young_modulus_pa)


def validate_field(modulus_pa: np.ndarray, params: ModelParams) -> np.ndarray:
    """Check a user-supplied cell field and return it as a float array.

    Raises
    ------
    FieldShapeError
        The shape is not ``(nz, nx)``.
    FieldValueError
        A value is non-finite or negative.
    """
    E = np.asarray(modulus_pa)
    if E.dtype.kind not in "iuf":
        raise FieldValueError(f"field values must be numbers (Pa), got dtype {E.dtype}")
    E = E.astype(float, copy=False)
    expected = (params.nz, params.nx)
    if E.shape != expected:
        raise FieldShapeError(
            f"field has shape {E.shape}, expected (nz, nx) = {expected}: nz rows along z, "
            "nx columns along x with column 0 at the leading edge"
        )
    bad = ~np.isfinite(E)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise FieldValueError(f"field value at row {i}, column {j} is {E[i, j]}; moduli must be finite (Pa)")
    if (E < 0).any():
        i, j = np.argwhere(E < 0)[0]
        raise FieldValueError(f"field value at row {i}, column {j} is {E[i, j]:g} Pa; moduli must not be negative")
    if not (E > 0).any():
        raise FieldValueError("field is zero everywhere; at least one cell needs a positive modulus (Pa)")
    return E


def column_stiffness(params: ModelParams, modulus_pa: np.ndarray) -> np.ndarray:
    """Column stiffness ``k_j = sum_i E_ij dx dz / t`` (N/m) of a ``(..., nz, nx)`` field."""
    E = np.asarray(modulus_pa, dtype=float)
    k: np.ndarray = E.sum(axis=-2) * (params.dx_m * params.dz_m / params.pad_thickness_m)
    return k


def validate_random_field(params: ModelParams, sigma_pa: float, patch_m: float) -> tuple[float, float]:
    """Check ``sigma`` and patch size of a random field; return them as floats."""
    sigma = real("sigma_pa", sigma_pa, minimum=0.0, what="standard deviation")
    s = real("patch_m", patch_m, what="patch size")
    if params.young_modulus_pa - TRUNCATION * sigma < 0:
        raise InvalidParameterError(
            "sigma_pa",
            f"E0 - 3 sigma = {(params.young_modulus_pa - 3 * sigma) / 1e6:g} MPa is negative "
            f"(E0 = {params.young_modulus_pa / 1e6:g} MPa, sigma = {sigma / 1e6:g} MPa); "
            f"use sigma <= E0 / 3 = {params.young_modulus_pa / 3e6:g} MPa",
        )
    if s <= 0:
        raise InvalidParameterError("patch_m", f"patch size must be positive, got {s:g} m")
    longest = max(params.pad_length_m, params.pad_width_m)
    if longest / s > _MAX_PATCHES_PER_AXIS:
        raise InvalidParameterError(
            "patch_m",
            f"patch size {s:g} m gives more than {_MAX_PATCHES_PER_AXIS} patches along the pad; "
            f"use at least {longest / _MAX_PATCHES_PER_AXIS:g} m",
        )
    return sigma, s


@dataclass(frozen=True, slots=True)
class _AxisLayout:
    """Patches along one axis grouped by the cells they fall in.

    ``members[indptr[g]:indptr[g+1]]`` are the patch indices of group ``g``;
    ``(rows, cols, vals)`` are the entries of the ``(n_cells, n_groups)`` fraction
    of each group sum that belongs to each cell (:meth:`spread`).
    """

    lengths: np.ndarray
    indptr: np.ndarray
    members: np.ndarray
    sum_w: np.ndarray
    sum_w2: np.ndarray
    rows: np.ndarray
    cols: np.ndarray
    vals: np.ndarray
    n_cells: int

    @property
    def count(self) -> np.ndarray:
        """Effective count ``(sum w)^2 / sum w^2`` of each group."""
        count: np.ndarray = self.sum_w**2 / self.sum_w2
        return count

    @property
    def n_groups(self) -> int:
        return int(self.sum_w.size)

    def spread(self) -> sp.csr_matrix:
        """The sparse ``(n_cells, n_groups)`` spreading matrix."""
        return sp.csr_matrix((self.vals, (self.rows, self.cols)), shape=(self.n_cells, self.n_groups))

    def is_identity(self) -> bool:
        """Whether each group is exactly one cell, in order (spreading is then the identity)."""
        n = self.n_cells
        return bool(
            self.n_groups == n
            and self.vals.size == n
            and np.array_equal(self.rows, np.arange(n))
            and np.array_equal(self.cols, np.arange(n))
            and np.all(self.vals == 1.0)
        )


def _axis_layout(length: float, n_cells: int, patch: float) -> _AxisLayout:
    n_patches = max(1, math.ceil(length / patch * (1 - 1e-12)))
    edges = np.arange(n_patches + 1, dtype=float)  # (in place below: long arrays for tiny patches)
    edges *= patch
    np.minimum(edges, length, out=edges)
    edges[-1] = length
    lengths = np.diff(edges)
    if n_cells == 1:  # one cell (a column's z extent): every patch inside it, one group
        indptr = np.array([0, n_patches])
        whole = np.add.reduceat(lengths, indptr[:-1])
        squares = np.add.reduceat(lengths * lengths, indptr[:-1])
        one = np.zeros(1, dtype=np.int64)
        return _AxisLayout(lengths, indptr, np.arange(n_patches), whole, squares, one, one, np.ones(1), 1)
    cell = length / n_cells
    lo = edges[:-1] / cell
    lo += _SNAP
    j_lo = np.clip(np.floor(lo, out=lo), 0, n_cells - 1, out=lo).astype(np.int64)
    hi = edges[1:] / cell
    hi -= _SNAP
    np.ceil(hi, out=hi)
    hi -= 1
    j_hi = np.clip(hi, 0, n_cells - 1, out=hi).astype(np.int64)
    np.maximum(j_hi, j_lo, out=j_hi)
    inside = j_lo == j_hi

    # groups of patches lying inside one cell: one group per such cell (patches are in x order)
    inside_idx = np.flatnonzero(inside)
    every = inside_idx.size == n_patches  # no patch straddles a cell boundary (small patches that tile)
    # j_lo is sorted (patches in x order): the cells are the starts of its runs of equal values
    inside_cells = j_lo if every else j_lo[inside_idx]
    run_starts = np.flatnonzero(np.r_[True, inside_cells[1:] != inside_cells[:-1]]) if inside_cells.size else inside_idx
    cells_in = inside_cells[run_starts]
    counts_in = np.diff(np.r_[run_starts, inside_cells.size])
    n_in = cells_in.size
    # straddling patches: one group each, spread over the cells they cover
    strad = np.flatnonzero(~inside)
    span = j_hi[strad] - j_lo[strad] + 1
    owner = np.repeat(np.arange(strad.size), span)
    offset = np.arange(owner.size) - np.repeat(np.cumsum(span) - span, span)
    cells_st = j_lo[strad][owner] + offset
    p_st = strad[owner]
    overlap = np.minimum(edges[p_st + 1], (cells_st + 1) * cell) - np.maximum(edges[p_st], cells_st * cell)
    overlap = np.clip(overlap, 0.0, None)
    total = np.bincount(owner, weights=overlap, minlength=strad.size)
    rows = np.concatenate([cells_in, cells_st])
    cols = np.concatenate([np.arange(n_in), n_in + owner])
    vals = np.concatenate([np.ones(n_in), overlap / total[owner]])
    sizes = np.concatenate([counts_in, np.ones(strad.size, dtype=np.int64)])
    indptr = np.concatenate([[0], np.cumsum(sizes)])
    flat = inside_idx if every else np.concatenate([inside_idx, strad])
    w = lengths if every else lengths[flat]
    sum_w = np.add.reduceat(w, indptr[:-1])
    sum_w2 = np.add.reduceat(w * w, indptr[:-1])
    return _AxisLayout(lengths, indptr, flat, sum_w, sum_w2, rows, cols, vals, n_cells)


@dataclass(frozen=True, slots=True)
class _Gather:
    """Cell ``i`` of a spread is ``sum_s weight_s[i] g[index_s[i]]``, its terms in increasing group order.

    ``first`` holds every cell's first term (``(index, weight)``, each ``(n_cells,)``);
    ``rest[s]`` the ``s + 1``-th terms of the cells that have one (``(cells, index, weight)``).
    The terms add up exactly as a sparse product with the spreading matrix adds them.
    """

    first: tuple[np.ndarray, np.ndarray]
    rest: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]


def _spread_gather(spread: sp.csr_matrix) -> _Gather:
    spread = spread.tocsr()
    spread.sort_indices()
    counts = np.diff(spread.indptr)
    n = spread.shape[0]
    index, weight = np.zeros(n, dtype=np.intp), np.zeros(n)  # a cell without a term: 0 g (exact zero)
    has = counts > 0
    index[has], weight[has] = spread.indices[spread.indptr[:-1][has]], spread.data[spread.indptr[:-1][has]]
    rest = []
    for s in range(1, int(counts.max(initial=0))):
        cells = np.flatnonzero(counts > s)
        at = spread.indptr[cells] + s
        rest.append((cells, spread.indices[at].astype(np.intp), spread.data[at]))
    return _Gather((index, weight), tuple(rest))


class PatchSampler:
    """Draws group sums of a patch field for a fixed geometry and patch size.

    Parameters
    ----------
    params
        Model parameters (pad size, grid, ``E0``).
    sigma_pa
        Standard deviation of the patch modulus (Pa).
    patch_m
        Patch edge ``s`` (m).
    cells
        ``"columns"`` for column stiffnesses (``z`` summed), ``"cells"`` for the full
        ``(nz, nx)`` modulus field.
    min_aggregate_count
        Groups with at least this effective count are drawn as one normal;
        ``math.inf`` draws every patch.

    Notes
    -----
    A batch of ``n`` samples consumes one ``(n, n_normal + n_truncated)`` draw of
    standard normals (aggregated groups first, then the patches drawn one by one),
    then redraws of the truncated part's values beyond ``+-3`` in order, so the
    fields depend only on the generator's state.
    """

    def __init__(
        self,
        params: ModelParams,
        sigma_pa: float,
        patch_m: float,
        *,
        cells: str = "columns",
        min_aggregate_count: float = AGGREGATE_MIN_COUNT,
    ) -> None:
        sigma, s = validate_random_field(params, sigma_pa, patch_m)
        if cells not in ("columns", "cells"):
            raise InvalidParameterError("cells", f"must be 'columns' or 'cells', got {cells!r}")
        self.params = params
        self.sigma_pa = sigma
        self.patch_m = s
        self.cells = cells
        lx = _axis_layout(params.pad_length_m, params.nx, s)
        lz = _axis_layout(params.pad_width_m, params.nz if cells == "cells" else 1, s)
        self._lx, self._lz = lx, lz
        # each x-group is exactly one cell, in order (patches no larger than a cell that tile
        # it): spreading is the identity, and multiplying by it is skipped (bit for bit the same)
        self._spread_identity = lx.is_identity()
        spread_x = lx.spread() if cells == "cells" or not self._spread_identity else None
        self._gather = _spread_gather(spread_x) if spread_x is not None and cells == "columns" else None
        self._spreads = (lz.spread(), spread_x) if cells == "cells" else None
        count = lx.count[:, None] * lz.count[None, :]
        agg = count >= min_aggregate_count
        self._shape = count.shape
        e0 = params.young_modulus_pa
        self._mean = e0 * lx.sum_w[:, None] * lz.sum_w[None, :]
        gx_a, gz_a = np.nonzero(agg)
        self._agg_index = np.ravel_multi_index((gx_a, gz_a), self._shape)
        self._agg_std = np.sqrt(TRUNCATED_VARIANCE * lx.sum_w2[gx_a] * lz.sum_w2[gz_a]) * sigma
        # when every group is aggregated: normal k feeds group agg_index[k]
        self._inverse = np.argsort(self._agg_index)
        self._agg_std_full = self._agg_std[self._inverse]
        self._agg_in_order = bool(np.array_equal(self._agg_index, np.arange(self._mean.size)))
        # patch-by-patch groups: flat list of (weight, group) over their patches
        # patch-by-patch groups: flat (weight, group) lists over their patches, row-major in
        # (x-group, z-group) and, inside a group, x-patch-major
        gx_i, gz_i = np.nonzero(~agg)
        size_x = np.diff(lx.indptr)[gx_i]
        size_z = np.diff(lz.indptr)[gz_i]
        total = size_x * size_z
        owner_k = np.repeat(np.arange(gx_i.size), total)
        local = np.arange(owner_k.size) - np.repeat(np.cumsum(total) - total, total)
        px = lx.members[lx.indptr[gx_i][owner_k] + local // size_z[owner_k]]
        pz = lz.members[lz.indptr[gz_i][owner_k] + local % size_z[owner_k]]
        self._ind_w = lx.lengths[px] * lz.lengths[pz]
        owner = (gx_i * self._shape[1] + gz_i)[owner_k]
        self._ind_groups, self._ind_starts = np.unique(owner, return_index=True)
        self._ind_w_sigma = self._ind_w * sigma

    @property
    def group_shape(self) -> tuple[int, int]:
        """``(n_gx, n_gz)``: the group sums of one sample (:meth:`group_sums`)."""
        return (int(self._shape[0]), int(self._shape[1]))

    @property
    def n_normal(self) -> int:
        """Standard normals drawn per sample (aggregated groups)."""
        return int(self._agg_index.size)

    @property
    def n_truncated(self) -> int:
        """Truncated normals drawn per sample (patches drawn one by one)."""
        return int(self._ind_w.size)

    def group_sums(self, normals: np.ndarray, truncated: np.ndarray, *, overwrite: bool = False) -> np.ndarray:
        """Group sums ``G`` (Pa m^2), ``(n, n_gx, n_gz)``, from :meth:`draw_normals`' numbers.

        ``overwrite``: the sums may be computed in ``normals`` itself (when every group is
        drawn as one normal, in order; the same operations, no new array).
        """
        n = normals.shape[0]
        mean = self._mean.ravel()
        if self._agg_in_order and overwrite:
            G = np.multiply(normals, self._agg_std, out=normals)
            G += mean
        elif self._agg_in_order:
            G = normals * self._agg_std + mean
        elif self._agg_index.size == mean.size:
            G = normals[:, self._inverse] * self._agg_std_full + mean
        else:
            G = np.broadcast_to(mean, (n, mean.size)).copy()
            if self._agg_index.size:
                G[:, self._agg_index] += normals * self._agg_std
        if self._ind_w.size:
            contrib = np.add.reduceat(truncated * self._ind_w_sigma, self._ind_starts, axis=1)
            G[:, self._ind_groups] += contrib
        sums: np.ndarray = G.reshape(n, *self._shape)
        return sums

    def draw_normals(
        self, rng: np.random.Generator, n: int, *, out: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Draw the random numbers of ``n`` samples from ``rng``.

        Returns ``(normals, truncated)``: ``(n, n_normal)`` standard normals for the
        aggregated groups and ``(n, n_truncated)`` standard normals truncated to
        ``+-3`` (by rejection: out-of-range values are redrawn in place, in order)
        for the patches drawn one by one; views of ``out`` (C-contiguous,
        ``(n, n_normal + n_truncated)``) when given, which is filled with the same numbers.
        """
        shape = (n, self.n_normal + self.n_truncated)
        if out is None:
            z = rng.standard_normal(shape)
        else:
            if out.shape != shape:
                raise InvalidParameterError("out", f"must have shape {shape}, got {out.shape}")
            z = rng.standard_normal(out=out)
        t = z[:, self.n_normal :]
        if t.size:
            # in C order, as a boolean mask assigns (flat indices: faster than a 2-D nonzero;
            # two comparisons: byte masks instead of a float temporary of the whole draw)
            rows, cols = np.divmod(np.flatnonzero((t > TRUNCATION) | (t < -TRUNCATION)), t.shape[1])
            while rows.size:  # only the redrawn values are checked again
                redrawn = rng.standard_normal(rows.size)
                t[rows, cols] = redrawn
                still = np.abs(redrawn) > TRUNCATION
                rows, cols = rows[still], cols[still]
        return z[:, : self.n_normal], t

    def columns_from_sums(self, G: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
        """Column stiffness ``(n, nx)`` (N/m) from group sums (``cells="columns"``), into ``out`` if given."""
        g = G.sum(axis=2) if G.shape[2] > 1 else G[:, :, 0]  # z is one group
        t = self.params.pad_thickness_m
        if self._spread_identity:
            identity: np.ndarray = np.divide(g, t, out=out)
            return identity
        assert self._gather is not None
        index, weight = self._gather.first
        # each column's few group terms, in increasing group order (a sparse product's additions);
        # the further terms only where a column has them (the boundaries of the patches)
        k: np.ndarray = np.multiply(g[:, index], weight, out=out)
        for cells, idx, w in self._gather.rest:
            k[:, cells] += g[:, idx] * w
        k /= t
        return k

    def cells_from_sums(self, G: np.ndarray) -> np.ndarray:
        """Cell moduli ``(n, nz, nx)`` (Pa) from group sums (``cells="cells"``)."""
        p = self.params
        if self._spreads is None:
            raise InvalidParameterError("cells", "this sampler draws column stiffnesses (cells='columns')")
        spread_z, spread_x = self._spreads
        out = np.empty((G.shape[0], p.nz, p.nx))
        for i, g in enumerate(G):
            out[i] = np.asarray(spread_z @ (spread_x @ g).T)
        return out / (p.dx_m * p.dz_m)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Draw ``n`` samples: ``(n, nx)`` column stiffness or ``(n, nz, nx)`` moduli."""
        G = self.group_sums(*self.draw_normals(rng, n))
        return self.columns_from_sums(G) if self.cells == "columns" else self.cells_from_sums(G)


def sample_column_stiffness(
    params: ModelParams,
    sigma_pa: float,
    patch_m: float,
    size: int,
    rng: np.random.Generator,
    *,
    min_aggregate_count: float = AGGREGATE_MIN_COUNT,
) -> np.ndarray:
    """Draw column stiffnesses of random patch fields.

    Parameters
    ----------
    params
        Model parameters.
    sigma_pa
        Standard deviation of the patch modulus (Pa), ``E0 - 3 sigma >= 0``.
    patch_m
        Patch edge (m), any size from far below a cell to beyond the pad.
    size
        Number of samples.
    rng
        Source of randomness.
    min_aggregate_count
        See :class:`PatchSampler`; ``math.inf`` draws every patch.

    Returns
    -------
    numpy.ndarray
        ``(size, nx)`` column stiffness ``k_j`` (N/m).
    """
    sampler = PatchSampler(params, sigma_pa, patch_m, cells="columns", min_aggregate_count=min_aggregate_count)
    return sampler.sample(rng, size)


def sample_cell_modulus(
    params: ModelParams,
    sigma_pa: float,
    patch_m: float,
    rng: np.random.Generator,
    *,
    min_aggregate_count: float = AGGREGATE_MIN_COUNT,
) -> np.ndarray:
    """Draw one full ``(nz, nx)`` cell modulus field (Pa) of a random patch field."""
    sampler = PatchSampler(params, sigma_pa, patch_m, cells="cells", min_aggregate_count=min_aggregate_count)
    field: np.ndarray = sampler.sample(rng, 1)[0]
    return field
