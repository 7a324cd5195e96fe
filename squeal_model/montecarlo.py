"""Monte-Carlo studies over random stiffness fields (spec section 6).

Sample ``i`` of a study with seed ``K`` draws its field from block
``i // RNG_BLOCK`` whose generator is ``SeedSequence(K, spawn_key=(block,))``
(the ``block``-th child of ``SeedSequence(K).spawn``); within a block the samples
take consecutive rows of one draw. Any chunking into batches or processes that
computes sample ``i`` therefore computes the same sample.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace

import numpy as np

from ._checks import non_negative_real, whole
from ._streams import RNG_BLOCK, block_generator
from ._threads import Threads, study_threads
from .contact import solve_equilibrium_batch
from .correlated import CorrelatedSampler, validate_correlated, validate_field_tolerance
from .errors import CancelledError, InvalidParameterError
from .fields import PatchSampler, validate_random_field
from .modes import DEFAULT_INSTABILITY_TOLERANCE, complex_modes_batch, validate_tolerance
from .params import ModelParams
from .results import FrequencyStats, StudyResult, TransientStudyResult

__all__ = [
    "DEFAULT_AUDIBLE_VELOCITY_M_PER_S",
    "DEFAULT_TRANSIENT_MAX_S",
    "RNG_BLOCK",
    "SHARED_MAX_SAMPLES",
    "SampleBatch",
    "StudyPoint",
    "TransientSampleBatch",
    "run_studies",
    "run_study",
    "run_transient_study",
    "sample_cells",
    "sample_range",
    "summarise",
    "summarise_range",
    "summarise_transient",
    "transient_sample_range",
    "wilson_interval",
    "with_field_tolerance",
]

_MAX_SAMPLES = 100_000_000
#: Samples per progress report and cancellation check of correlated fields (slower to draw).
_CORRELATED_CHUNK = 64
#: Largest study whose random numbers :func:`run_studies` keeps to share between points.
SHARED_MAX_SAMPLES = 4096
#: Threads of a study in one process by default (numpy's random draws and LAPACK calls release the GIL).
_DEFAULT_THREADS = 2

Sampler = PatchSampler | CorrelatedSampler

#: A transient study's samples run until their first peak or this long (s, spec section 15).
DEFAULT_TRANSIENT_MAX_S = 0.2
#: Peak disc velocity above which a sample counts as audible (m/s, spec section 15).
DEFAULT_AUDIBLE_VELOCITY_M_PER_S = 1e-3


@dataclass(frozen=True, slots=True, kw_only=True)
class StudyPoint:
    """One Monte-Carlo study point.

    The random field is either the paper's patch field (``patch_m``, spec section 5)
    or a correlated field (``kernel`` and ``correlation_m``, spec section 11).

    Attributes
    ----------
    mu
        Friction coefficient.
    sigma_pa
        Standard deviation of the patch (or cell) modulus (Pa).
    patch_m
        Patch edge (m) of a patch field; ``None`` for a correlated field.
    n_samples
        Number of random fields.
    seed
        Seed of the study's ``SeedSequence``.
    kernel
        ``"exponential"`` or ``"squared-exponential"`` for a correlated field, else ``None``.
    correlation_m
        Correlation length ``l`` (m) of a correlated field.
    marginal
        ``"truncnormal"`` (the paper's law; the only one of patch fields) or ``"lognormal"``.
    field_tolerance
        ``0`` (exact, default), or the error a correlated field's covariance entries may have
        (``0 <= t < 1``, spec section 11 amendment); the result then names it and the bound.
    """

    mu: float
    sigma_pa: float
    patch_m: float | None = None
    n_samples: int
    seed: int
    kernel: str | None = None
    correlation_m: float | None = None
    marginal: str = "truncnormal"
    field_tolerance: float = 0.0

    @property
    def correlated(self) -> bool:
        """Whether the point's fields are correlated fields (spec section 11)."""
        return self.kernel is not None

    def validate(self, params: ModelParams) -> None:
        """Check the point against the model parameters (raises InvalidParameterError)."""
        non_negative_real("mu", self.mu, what="friction coefficient")
        tolerance = validate_field_tolerance(self.field_tolerance)
        if self.kernel is None and tolerance != 0.0:
            raise InvalidParameterError("field_tolerance", "applies to correlated fields only (patch fields are exact)")
        if self.kernel is None:
            if self.correlation_m is not None:
                raise InvalidParameterError("kernel", "a correlation length needs a kernel (exponential, ...)")
            if self.patch_m is None:
                raise InvalidParameterError("patch_m", "give a patch size, or a kernel and a correlation length")
            if self.marginal != "truncnormal":
                raise InvalidParameterError("marginal", "patch fields have the truncated normal law only")
            validate_random_field(params, self.sigma_pa, self.patch_m)
        else:
            if self.patch_m is not None:
                raise InvalidParameterError("patch_m", "give a patch size or a correlated field, not both")
            if self.correlation_m is None:
                raise InvalidParameterError("correlation_m", f"the {self.kernel} kernel needs a correlation length")
            validate_correlated(params, self.sigma_pa, self.kernel, self.correlation_m, self.marginal)
        whole("n_samples", self.n_samples, minimum=1, maximum=_MAX_SAMPLES)
        whole("seed", self.seed, minimum=0)

    def sampler(self, params: ModelParams, *, threads: int | None = None) -> Sampler:
        """The field sampler of this point (call :meth:`validate` first); ``threads`` of a correlated sampler."""
        if self.kernel is None:
            assert self.patch_m is not None
            return PatchSampler(params, self.sigma_pa, self.patch_m)
        assert self.correlation_m is not None
        return CorrelatedSampler(
            params,
            self.sigma_pa,
            self.kernel,
            self.correlation_m,
            self.marginal,
            threads=threads,
            field_tolerance=self.field_tolerance,
        )

    def covariance_error_bound(self, params: ModelParams) -> float | None:
        """The bound on any covariance entry's error of a point with a ``field_tolerance`` (``None`` when exact).

        Plans the point's sampler (call :meth:`validate` first).
        """
        if self.kernel is None or self.field_tolerance == 0.0:
            return None
        sampler = self.sampler(params, threads=1)
        assert isinstance(sampler, CorrelatedSampler)
        return sampler.embedding.covariance_error


def with_field_tolerance(result: StudyResult, point: StudyPoint, bound: float | None) -> StudyResult:
    """``result`` naming the point's ``field_tolerance`` and ``bound`` (unchanged for an exact point)."""
    if bound is None:
        return result
    return replace(result, field_tolerance=float(point.field_tolerance), covariance_error_bound=bound)


@dataclass(frozen=True, slots=True)
class SampleBatch:
    """Per-sample results of samples ``start <= i < stop``."""

    start: int
    stop: int
    unstable: np.ndarray
    frequency_hz: np.ndarray
    growth_rate_per_s: np.ndarray


def _column_draws(sampler: Sampler, seed: int, start: int, stop: int) -> np.ndarray:
    """Column stiffness ``(stop - start, nx)`` of samples ``start..stop`` of stream ``seed``."""
    if isinstance(sampler, CorrelatedSampler):
        return sampler.columns(seed, start, stop)
    blocks = range(start // RNG_BLOCK, (stop - 1) // RNG_BLOCK + 1)
    # block by block (every step works row by row: a sample's stiffness does not depend on the
    # other rows), into a column-major array, as the statics' run sums read it
    k = np.empty((sampler.params.nx, stop - start)).T
    _blocks_into(k, sampler, seed, start, stop, blocks)
    return k


def _blocks_into(k: np.ndarray, sampler: PatchSampler, seed: int, start: int, stop: int, blocks: range) -> None:
    """Column stiffnesses of the samples of ``blocks`` within ``start..stop`` into ``k`` (row 0: sample ``start``).

    One scratch array takes each block's draws in turn, and the group sums are formed in
    it where they can be: no fresh memory per block (a fresh array is mapped and faulted in).
    """
    scratch = np.empty((RNG_BLOCK, sampler.n_normal + sampler.n_truncated))
    for block in blocks:
        b0 = block * RNG_BLOCK
        z, t = sampler.draw_normals(block_generator(seed, block), RNG_BLOCK, out=scratch)
        lo, hi = max(start, b0) - b0, min(stop, b0 + RNG_BLOCK) - b0
        G = sampler.group_sums(z[lo:hi], t[lo:hi], overwrite=True)
        sampler.columns_from_sums(G, out=k[b0 + lo - start : b0 + hi - start])


def sample_range(
    params: ModelParams,
    point: StudyPoint,
    start: int,
    stop: int,
    *,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    batch_size: int = 1024,
    sampler: Sampler | None = None,
) -> SampleBatch:
    """Compute samples ``start <= i < stop`` of a study point (a picklable worker task).

    Returns
    -------
    SampleBatch
        Unstable flags ``(m,)`` and frequencies and growth rates ``(m, 3)``, sorted by frequency.
    """
    sampler = sampler or point.sampler(params)
    parts = [
        _solve_batch(
            params, point.mu, b0, _column_draws(sampler, point.seed, b0, min(stop, b0 + batch_size)), tolerance
        )
        for b0 in range(start, stop, batch_size)
    ]
    return SampleBatch(
        start=start,
        stop=stop,
        unstable=np.concatenate([b.unstable for b in parts]),
        frequency_hz=np.concatenate([b.frequency_hz for b in parts]),
        growth_rate_per_s=np.concatenate([b.growth_rate_per_s for b in parts]),
    )


def _solve_batch(
    params: ModelParams, mu: float, start: int, k: np.ndarray, tolerance: float, threads: Threads | None = None
) -> SampleBatch:
    """Equilibria and modes of the samples from ``start`` with column stiffnesses ``k`` (one vectorised batch)."""
    eq = solve_equilibrium_batch(params, k, mu)
    modes = complex_modes_batch(params, eq.stiffness, tolerance=tolerance, threads=threads)
    return SampleBatch(
        start=start,
        stop=start + k.shape[0],
        unstable=modes.system_unstable,
        frequency_hz=modes.frequency_hz,
        growth_rate_per_s=modes.growth_rate_per_s,
    )


def _threaded_patch_batch(
    params: ModelParams,
    point: StudyPoint,
    sampler: PatchSampler,
    start: int,
    stop: int,
    tolerance: float,
    threads: Threads,
) -> SampleBatch:
    """Samples ``start..stop`` (whole random-stream blocks but the last) with their heavy steps on ``threads``.

    The threads draw the blocks' fields (each its share of whole blocks), this thread
    solves the statics of the whole batch (the active-set iteration's short numpy calls
    would only contend for the GIL if split), and the threads share its eigenvalue calls
    (see :mod:`._threads`).
    """
    k = np.empty((params.nx, stop - start)).T  # column-major, as the run sums read it
    first = start // RNG_BLOCK

    def draw(lo: int, hi: int) -> None:
        _blocks_into(k, sampler, point.seed, start, stop, range(first + lo, first + hi))

    threads.map(draw, (stop - 1) // RNG_BLOCK + 1 - first, minimum=1)
    return _solve_batch(params, point.mu, start, k, tolerance, threads)


def sample_cells(params: ModelParams, point: StudyPoint, start: int, stop: int) -> np.ndarray:
    """Cell moduli ``(stop - start, nz, nx)`` (Pa) of samples ``start <= i < stop`` of a study point.

    For a correlated point these are exactly the fields the study analyses (its column
    stiffnesses are their column sums). For a patch point they come from the same
    per-block streams, but a study draws column sums directly (spec section 5) with other
    numbers, so the maps have the study's law without being its samples.
    """
    point.validate(params)
    sampler = point.sampler(params)
    if isinstance(sampler, CorrelatedSampler):
        return sampler.cells(point.seed, start, stop)
    assert point.patch_m is not None
    cells = PatchSampler(params, point.sigma_pa, point.patch_m, cells="cells")
    out = np.empty((stop - start, params.nz, params.nx))
    for block in range(start // RNG_BLOCK, (stop - 1) // RNG_BLOCK + 1):
        b0 = block * RNG_BLOCK
        lo, hi = max(start, b0) - b0, min(stop, b0 + RNG_BLOCK) - b0
        z, t = cells.draw_normals(block_generator(point.seed, block), RNG_BLOCK)  # whole blocks: chunk-free
        out[b0 + lo - start : b0 + hi - start] = cells.cells_from_sums(cells.group_sums(z[lo:hi], t[lo:hi]))
    return out


def wilson_interval(successes: int, trials: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default)."""
    if trials <= 0:
        raise InvalidParameterError("trials", f"must be positive, got {trials}")
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return low, high


def summarise(batches: list[SampleBatch], *, histogram_bins: int | None = None) -> StudyResult:
    """Combine per-sample batches (in any order) into a study result."""
    batches = sorted(batches, key=lambda b: b.start)
    unstable = np.concatenate([b.unstable for b in batches])
    freq = np.concatenate([b.frequency_hz for b in batches])
    growth = np.concatenate([b.growth_rate_per_s for b in batches])
    n = unstable.size
    count = int(unstable.sum())
    return StudyResult(
        samples=n,
        unstable=count,
        ci95=wilson_interval(count, n),
        modes=FrequencyStats.of_modes(freq, histogram_bins),
        unstable_mask=unstable,
        frequency_hz=freq,
        growth_rate_per_s=growth,
    )


def _chunks(n: int, size: int) -> Iterator[tuple[int, int]]:
    for a in range(0, n, size):
        yield a, min(n, a + size)


def _thread_count(threads: int | None) -> int:
    if threads is None:
        return max(1, min(_DEFAULT_THREADS, os.cpu_count() or 1))
    return whole("threads", threads, minimum=1)


def run_study(
    params: ModelParams,
    point: StudyPoint,
    *,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    batch_size: int = 1024,
    workers: int = 1,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
    histogram_bins: int | None = None,
) -> StudyResult:
    """Run one Monte-Carlo study point.

    Parameters
    ----------
    params
        Model parameters.
    point
        ``mu``, ``sigma``, patch size, number of samples, seed.
    tolerance
        Instability tolerance of spec section 4.
    batch_size
        Samples per vectorised batch; does not change the result.
    workers
        Processes; ``1`` computes in this process. Does not change the result.
    threads
        Threads of a study computed in this process (``workers=1``): a patch-field
        study draws its random-stream blocks and computes its eigenvalues on all of
        them and solves the statics on the calling thread (see ``squeal_model._threads``);
        a correlated study's sampler splits each chunk's units between them. ``None``:
        two, or one on a single-CPU machine. Does not change the result.
    progress
        Called as ``progress(done, total)`` after each batch.
    cancelled
        Polled between batches; when it returns ``True`` the study stops with
        :class:`~squeal_model.errors.CancelledError`.
    histogram_bins
        Add a frequency histogram with this many bins to each mode's statistics.

    Returns
    -------
    StudyResult
    """
    point.validate(params)
    validate_tolerance(tolerance)
    whole("batch_size", batch_size, minimum=1)
    whole("workers", workers, minimum=1)
    n_threads = _thread_count(threads)
    n = int(point.n_samples)
    batches: list[SampleBatch] = []
    done = 0

    def check() -> None:
        if cancelled is not None and cancelled():
            raise CancelledError(f"study cancelled after {done} of {n} samples")

    def collect(pool: Executor, chunks: Iterator[tuple[int, int]], sampler: Sampler | None) -> None:
        nonlocal done
        pending: set[Future[SampleBatch]] = {
            pool.submit(sample_range, params, point, a, b, tolerance=tolerance, batch_size=batch_size, sampler=sampler)
            for a, b in chunks
        }
        try:
            while pending:
                finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                for fut in finished:
                    batch = fut.result()
                    batches.append(batch)
                    done += batch.stop - batch.start
                    if progress is not None:
                        progress(done, n)
                check()
        finally:
            for fut in pending:
                fut.cancel()

    if workers == 1:
        sampler = point.sampler(params, threads=n_threads)
        # a patch study on several threads: batches of whole random-stream blocks (no block drawn twice)
        threaded_patch = n_threads > 1 and n > RNG_BLOCK and isinstance(sampler, PatchSampler)
        if threaded_patch:
            step = max(RNG_BLOCK, batch_size // RNG_BLOCK * RNG_BLOCK)
        else:
            step = min(batch_size, _CORRELATED_CHUNK) if point.correlated else batch_size
        with study_threads(n_threads if threaded_patch or point.correlated else 1) as shared:
            for a, b in _chunks(n, step):
                check()
                if shared is not None and isinstance(sampler, PatchSampler):
                    batch = _threaded_patch_batch(params, point, sampler, a, b, tolerance, shared)
                elif isinstance(sampler, CorrelatedSampler):  # its units drawn on the study's threads
                    batch = _solve_batch(
                        params, point.mu, a, sampler.columns(point.seed, a, b, threads=shared), tolerance
                    )
                else:
                    batch = sample_range(
                        params, point, a, b, tolerance=tolerance, batch_size=batch_size, sampler=sampler
                    )
                batches.append(batch)
                done = b
                if progress is not None:
                    progress(done, n)
        bound = sampler.embedding.covariance_error if isinstance(sampler, CorrelatedSampler) else None
        return with_field_tolerance(
            summarise(batches, histogram_bins=histogram_bins), point, bound if point.field_tolerance else None
        )

    chunk = max(1, min(batch_size, math.ceil(n / workers)))
    if point.correlated:
        chunk = min(chunk, 4 * _CORRELATED_CHUNK)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        collect(pool, _chunks(n, chunk), None)
    return with_field_tolerance(
        summarise(batches, histogram_bins=histogram_bins), point, point.covariance_error_bound(params)
    )


def _same_field(a: StudyPoint, b: StudyPoint) -> bool:
    """Whether two patch-field points draw the same column stiffnesses (all but ``mu`` equal)."""
    return (a.sigma_pa, a.patch_m, a.n_samples, a.seed) == (b.sigma_pa, b.patch_m, b.n_samples, b.seed)


def run_studies(
    params: ModelParams,
    points: Sequence[StudyPoint],
    *,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    progress: Callable[[int, int], None] | None = None,
) -> list[StudyResult]:
    """Run several study points in this process, sharing the work they have in common.

    Each result is the :func:`run_study` result of its point, bit for bit: patch-field
    points with the same seed, number of samples and patch layout draw the same random
    numbers (spec section 6), which are drawn once; points that differ only in ``mu``
    have the same column stiffnesses, which are computed once. Correlated-field points,
    and points of more than :data:`SHARED_MAX_SAMPLES` samples (whose shared numbers
    would take too much memory), are run one by one.

    Parameters
    ----------
    params
        Model parameters.
    points
        The study points, in any order.
    tolerance
        Instability tolerance of spec section 4.
    progress
        Called as ``progress(done, total)`` after each point.

    Returns
    -------
    list of StudyResult
        In the order of ``points``.
    """
    validate_tolerance(tolerance)
    for point in points:
        point.validate(params)
    total = len(points)
    results: list[StudyResult | None] = [None] * total
    done = 0

    def finish(i: int, result: StudyResult) -> None:
        nonlocal done
        results[i] = result
        done += 1
        if progress is not None:
            progress(done, total)

    # patch points grouped by what their random numbers depend on: seed, samples, patch size
    groups: dict[tuple[int, int, float], list[int]] = {}
    for i, point in enumerate(points):
        if point.correlated or point.n_samples > SHARED_MAX_SAMPLES:
            finish(i, run_study(params, point, tolerance=tolerance))
        else:
            assert point.patch_m is not None
            groups.setdefault((point.seed, point.n_samples, point.patch_m), []).append(i)
    for (seed, n, _), members in groups.items():
        members.sort(key=lambda i: (points[i].sigma_pa, points[i].mu))
        blocks = range(math.ceil(n / RNG_BLOCK))
        draws: dict[tuple[int, int], list[tuple[np.ndarray, np.ndarray]]] = {}
        k: np.ndarray | None = None
        for j, i in enumerate(members):
            point = points[i]
            if k is None or not _same_field(points[members[j - 1]], point):
                sampler = point.sampler(params)
                assert isinstance(sampler, PatchSampler)
                shape = (sampler.n_normal, sampler.n_truncated)  # what the draws depend on
                if shape not in draws:
                    draws[shape] = [sampler.draw_normals(block_generator(seed, b), RNG_BLOCK) for b in blocks]
                k = np.empty((params.nx, n)).T
                for b, (z, t) in zip(blocks, draws[shape], strict=True):
                    b0, b1 = b * RNG_BLOCK, min(n, (b + 1) * RNG_BLOCK)
                    k[b0:b1] = sampler.columns_from_sums(sampler.group_sums(z[: b1 - b0], t[: b1 - b0]))
            # run_study's default batches (the result does not depend on them)
            finish(i, summarise([_solve_batch(params, point.mu, a, k[a:b], tolerance) for a, b in _chunks(n, 1024)]))
    return [r for r in results if r is not None]


@dataclass(frozen=True, slots=True)
class TransientSampleBatch:
    """Per-sample results of samples ``start <= i < stop`` of a transient study point.

    Attributes
    ----------
    modal
        The samples' modal results (those of :func:`sample_range`).
    peak_velocity_m_per_s, first_peak_m, first_peak_time_s, saturated
        ``(m,)`` each, as in :class:`squeal_model.results.TransientStudyResult`.
    """

    modal: SampleBatch
    peak_velocity_m_per_s: np.ndarray
    first_peak_m: np.ndarray
    first_peak_time_s: np.ndarray
    saturated: np.ndarray


def _transient_options(max_duration_s: float, audible_velocity_m_per_s: float) -> tuple[float, float]:
    max_s = non_negative_real("max_duration_s", max_duration_s, what="maximum duration")
    if max_s <= 0:
        raise InvalidParameterError("max_duration_s", f"must be positive, got {max_s:g}")
    limit = non_negative_real("audible_velocity_m_per_s", audible_velocity_m_per_s, what="velocity threshold")
    return max_s, limit


def _transient_batch(
    params: ModelParams,
    point: StudyPoint,
    sampler: Sampler,
    a: int,
    b: int,
    pool: Executor,
    *,
    max_duration_s: float,
    perturbation_m: float,
    tolerance: float,
) -> TransientSampleBatch:
    """Samples ``a <= i < b`` (one vectorised batch of equilibria and modes, the transients on ``pool``)."""
    from .transient import TransientSystem, saturation

    m = b - a
    peak_v = np.empty(m)
    peak_y = np.empty(m)
    peak_t = np.empty(m)
    saturated = np.empty(m, dtype=bool)

    def one(task: tuple[int, np.ndarray, np.ndarray]) -> None:
        j, k, q = task
        r = saturation(
            TransientSystem(params, k),
            mu=point.mu,
            max_duration_s=max_duration_s,
            perturbation_m=perturbation_m,
            q_eq=q,
        )
        peak_v[j] = r.peak_disc_velocity_m_per_s
        peak_y[j] = r.first_peak_disc_displacement_m
        peak_t[j] = r.first_peak_time_s
        saturated[j] = r.saturated

    k = _column_draws(sampler, point.seed, a, b)
    eq = solve_equilibrium_batch(params, k, point.mu)
    modes = complex_modes_batch(params, eq.stiffness, tolerance=tolerance)
    modal = SampleBatch(
        start=a,
        stop=b,
        unstable=modes.system_unstable,
        frequency_hz=modes.frequency_hz,
        growth_rate_per_s=modes.growth_rate_per_s,
    )
    kk = np.ascontiguousarray(k)
    list(pool.map(one, [(j, kk[j], eq.q[j]) for j in range(m)]))
    return TransientSampleBatch(modal, peak_v, peak_y, peak_t, saturated)


def transient_sample_range(
    params: ModelParams,
    point: StudyPoint,
    start: int,
    stop: int,
    *,
    max_duration_s: float = DEFAULT_TRANSIENT_MAX_S,
    perturbation_m: float = 1e-9,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    batch_size: int = 1024,
    threads: int | None = 1,
) -> TransientSampleBatch:
    """Samples ``start <= i < stop`` of a transient study point (a picklable worker task).

    The samples of :func:`run_transient_study` with the same point, bitwise, when ``start`` is
    a multiple of ``batch_size`` (the batches of equilibria and modes are the same).
    """
    point.validate(params)
    validate_tolerance(tolerance)
    whole("batch_size", batch_size, minimum=1)
    max_s, _ = _transient_options(max_duration_s, 0.0)
    sampler = point.sampler(params)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=_thread_count(threads)) as pool:
        parts = [
            _transient_batch(
                params,
                point,
                sampler,
                b0,
                min(stop, b0 + batch_size),
                pool,
                max_duration_s=max_s,
                perturbation_m=perturbation_m,
                tolerance=tolerance,
            )
            for b0 in range(start, stop, batch_size)
        ]
    modal = summarise_range([p.modal for p in parts], start, stop)
    return TransientSampleBatch(
        modal,
        np.concatenate([p.peak_velocity_m_per_s for p in parts]),
        np.concatenate([p.first_peak_m for p in parts]),
        np.concatenate([p.first_peak_time_s for p in parts]),
        np.concatenate([p.saturated for p in parts]),
    )


def summarise_range(parts: list[SampleBatch], start: int, stop: int) -> SampleBatch:
    """Consecutive batches joined into one batch of samples ``start..stop``."""
    return SampleBatch(
        start=start,
        stop=stop,
        unstable=np.concatenate([b.unstable for b in parts]),
        frequency_hz=np.concatenate([b.frequency_hz for b in parts]),
        growth_rate_per_s=np.concatenate([b.growth_rate_per_s for b in parts]),
    )


def summarise_transient(
    batches: Sequence[TransientSampleBatch],
    *,
    max_duration_s: float,
    audible_velocity_m_per_s: float,
    perturbation_m: float,
    histogram_bins: int | None = None,
) -> TransientStudyResult:
    """Combine transient batches (in any order) into a transient study result."""
    ordered = sorted(batches, key=lambda b: b.modal.start)
    return TransientStudyResult(
        modal=summarise([b.modal for b in ordered], histogram_bins=histogram_bins),
        max_duration_s=max_duration_s,
        audible_velocity_m_per_s=audible_velocity_m_per_s,
        perturbation_m=perturbation_m,
        peak_velocity_m_per_s=np.concatenate([b.peak_velocity_m_per_s for b in ordered]),
        first_peak_m=np.concatenate([b.first_peak_m for b in ordered]),
        first_peak_time_s=np.concatenate([b.first_peak_time_s for b in ordered]),
        saturated=np.concatenate([b.saturated for b in ordered]),
    )


def run_transient_study(
    params: ModelParams,
    point: StudyPoint,
    *,
    max_duration_s: float = DEFAULT_TRANSIENT_MAX_S,
    audible_velocity_m_per_s: float = DEFAULT_AUDIBLE_VELOCITY_M_PER_S,
    perturbation_m: float = 1e-9,
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
    batch_size: int = 1024,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
    histogram_bins: int | None = None,
) -> TransientStudyResult:
    """A study point whose every sample also runs the nonlinear transient (spec section 15).

    Sample ``i`` is the field of sample ``i`` of :func:`run_study` with the same point (the
    same random streams, the same column stiffnesses, the same equilibria and modes); its
    transient starts from that equilibrium plus a disc displacement ``perturbation_m`` and
    runs until its first peak or ``max_duration_s``. The samples' transients run on
    ``threads`` threads (the compiled loop releases the GIL); the result does not depend on
    their number.

    Returns
    -------
    TransientStudyResult
        The modal study and, per sample, the peak disc velocity and first peak.
    """
    point.validate(params)
    validate_tolerance(tolerance)
    whole("batch_size", batch_size, minimum=1)
    max_s, limit = _transient_options(max_duration_s, audible_velocity_m_per_s)
    n_threads = _thread_count(threads)
    n = int(point.n_samples)
    sampler = point.sampler(params)
    batches: list[TransientSampleBatch] = []

    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        for a, b in _chunks(n, batch_size):
            if cancelled is not None and cancelled():
                raise CancelledError(f"study cancelled after {a} of {n} samples")
            batches.append(
                _transient_batch(
                    params,
                    point,
                    sampler,
                    a,
                    b,
                    pool,
                    max_duration_s=max_s,
                    perturbation_m=perturbation_m,
                    tolerance=tolerance,
                )
            )
            if progress is not None:
                progress(b, n)
    return summarise_transient(
        batches,
        max_duration_s=max_s,
        audible_velocity_m_per_s=limit,
        perturbation_m=perturbation_m,
        histogram_bins=histogram_bins,
    )
