"""The reproduction campaign: study grids, the study-result cache and the homogeneous runs (spec sections 8, 9).

The study grids of the figures (:data:`SIGMA_GRID_MPA`, :data:`PATCH_GRID_MM`,
:data:`PATCH_SIGMAS_MPA`) carry every study-based target of spec section 8. Every
study point uses the same seed (:data:`DEFAULT_SEED` unless told otherwise): common
random numbers, so that neighbouring points of a curve differ by the physics rather
than by sampling noise. Single-sample pressure maps use the core's
:class:`~squeal_model.field_source.PatchField`, the field of
``squeal analyse --sigma-mpa S --patch-mm P --seed N``.

The module only computes: no files, no printing.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np

from .._checks import whole
from ..analysis import analyse, mu_grid, sweep
from ..errors import InvalidParameterError
from ..field_source import PatchField, resolve_field
from ..modes import DEFAULT_INSTABILITY_TOLERANCE
from ..montecarlo import StudyPoint, run_studies
from ..params import ModelParams
from ..results import Analysis, StudyResult, Sweep

__all__ = [
    "DEFAULT_SAMPLES",
    "DEFAULT_SEED",
    "FIG4_SIGMAS_MPA",
    "FIG6_SIGMAS_MPA",
    "FIG7_SIGMAS_MPA",
    "FIG9_PATCHES_MM",
    "MAP_SAMPLES",
    "PATCH_GRID_MM",
    "PATCH_SIGMAS_MPA",
    "REFERENCE_MU",
    "SIGMA_GRID_MPA",
    "SIGMA_SWEEP_PATCH_MM",
    "SWEEP_MU",
    "StudyCache",
    "StudyKey",
    "campaign_keys",
    "figure3_sweep",
    "homogeneous_analysis",
    "homogeneous_sweep",
    "patch_sweep_keys",
    "pressure_map",
    "sigma_sweep_keys",
    "studies_for",
]

#: Friction coefficient of the paper's reference case.
REFERENCE_MU = 0.3
#: Samples per study point (the paper's 1000 random tests).
DEFAULT_SAMPLES = 1000
#: Seed of every study point and first seed of the pressure maps.
DEFAULT_SEED = 2014
#: Number of seeded single-sample pressure maps behind the local-pressure target.
MAP_SAMPLES = 20
#: Figure 5: standard deviations (MPa), a preferred-number series, roughly logarithmic from 1 to 1000 MPa.
SIGMA_GRID_MPA: tuple[float, ...] = (
    1.0, 2.0, 3.0, 5.0, 7.0, 10.0, 15.0, 20.0, 30.0, 40.0,
    50.0, 60.0, 70.0, 100.0, 150.0, 200.0, 300.0, 500.0, 700.0, 1000.0,
)  # fmt: skip
#: Patch edge of the figure 5 sweep (mm).
SIGMA_SWEEP_PATCH_MM = 1.5
#: Figures 8 and 10: patch edges (mm), roughly logarithmic from 1 um to 5 mm.
PATCH_GRID_MM: tuple[float, ...] = (
    0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4, 0.7, 1.0, 1.5, 2.0, 3.0, 5.0,
)  # fmt: skip
#: Figures 8 and 10: the paper's standard deviations (MPa).
PATCH_SIGMAS_MPA: tuple[float, ...] = (3.0, 50.0, 100.0, 300.0, 500.0, 700.0, 1000.0)

#: The homogeneous friction sweep of figure 3: start, stop, step.
SWEEP_MU = (0.1, 1.0, 0.01)

#: Figure 4: standard deviations of the plotted densities (MPa).
FIG4_SIGMAS_MPA: tuple[float, ...] = (50.0, 100.0, 300.0, 500.0, 700.0, 1000.0)
#: Figure 6: standard deviations of the pressure maps (MPa), patch :data:`SIGMA_SWEEP_PATCH_MM`.
FIG6_SIGMAS_MPA: tuple[float, ...] = (10.0, 500.0, 1000.0)
#: Figure 7: standard deviations of the frequency dispersion (MPa), patch :data:`SIGMA_SWEEP_PATCH_MM`.
FIG7_SIGMAS_MPA: tuple[float, ...] = (50.0, 500.0, 1000.0)
#: Figure 9: patch edges of the pressure maps (mm) at sigma = 1000 MPa.
FIG9_PATCHES_MM: tuple[float, ...] = (2.0, 0.2, 0.005)

#: A study condition ``(mu, sigma_mpa, patch_mm)``.
StudyKey = tuple[float, float, float]


def _key(mu: float, sigma_mpa: float, patch_mm: float) -> StudyKey:
    return (round(float(mu), 9), round(float(sigma_mpa), 9), round(float(patch_mm), 12))


def sigma_sweep_keys(mu: float = REFERENCE_MU, patch_mm: float = SIGMA_SWEEP_PATCH_MM) -> list[StudyKey]:
    """Study conditions of figure 5: every sigma of :data:`SIGMA_GRID_MPA` at one patch size."""
    return [_key(mu, s, patch_mm) for s in SIGMA_GRID_MPA]


def patch_sweep_keys(mu: float) -> list[StudyKey]:
    """Study conditions of figures 8 and 10: :data:`PATCH_SIGMAS_MPA` x :data:`PATCH_GRID_MM` at one ``mu``."""
    return [_key(mu, s, p) for s in PATCH_SIGMAS_MPA for p in PATCH_GRID_MM]


def campaign_keys() -> list[StudyKey]:
    """All study conditions of figures 5, 8 and 10 (which include every study-based target), each once."""
    keys = sigma_sweep_keys() + patch_sweep_keys(REFERENCE_MU) + patch_sweep_keys(0.2) + patch_sweep_keys(0.6)
    return list(dict.fromkeys(keys))


def _run_points(params: ModelParams, points: list[StudyPoint], tolerance: float) -> list[StudyResult]:
    return run_studies(params, points, tolerance=tolerance)


class StudyCache:
    """Monte-Carlo results of study conditions, each computed once.

    Parameters
    ----------
    params
        Model parameters.
    samples
        Samples per study point.
    seed
        Seed of every study point (common random numbers).
    tolerance
        Instability tolerance of spec section 4.
    workers
        Processes over which :meth:`compute` spreads the study points (``1``: this
        process). The results do not depend on it.
    """

    def __init__(
        self,
        params: ModelParams,
        *,
        samples: int = DEFAULT_SAMPLES,
        seed: int = DEFAULT_SEED,
        tolerance: float = DEFAULT_INSTABILITY_TOLERANCE,
        workers: int = 1,
    ) -> None:
        whole("workers", workers, minimum=1)
        self.params = params
        self.samples = samples
        self.seed = seed
        self.tolerance = tolerance
        self.workers = workers
        self._results: dict[StudyKey, StudyResult] = {}
        # validate samples and seed now rather than at the first study
        self.point(REFERENCE_MU, 0.0, 1.0).validate(params)

    def point(self, mu: float, sigma_mpa: float, patch_mm: float) -> StudyPoint:
        """The study point of a condition (SI units, this cache's samples and seed)."""
        return StudyPoint(
            mu=float(mu),
            sigma_pa=float(sigma_mpa) * 1e6,
            patch_m=float(patch_mm) * 1e-3,
            n_samples=self.samples,
            seed=self.seed,
        )

    def __len__(self) -> int:
        return len(self._results)

    def __contains__(self, key: object) -> bool:
        return isinstance(key, tuple) and len(key) == 3 and _key(*key) in self._results

    def compute(self, keys: Iterable[StudyKey], *, progress: Callable[[int, int], None] | None = None) -> None:
        """Compute the conditions ``(mu, sigma_mpa, patch_mm)`` not yet known.

        ``progress(done, total)`` is called after each point, counting the missing points only.
        """
        missing = [k for k in dict.fromkeys(_key(*k) for k in keys) if k not in self._results]
        points = [self.point(*k) for k in missing]
        for p in points:
            p.validate(self.params)
        total = len(missing)
        if self.workers == 1 or total <= 1:
            # one pass: points of one patch size share their random numbers, of one field their stiffnesses
            for key, result in zip(
                missing, run_studies(self.params, points, tolerance=self.tolerance, progress=progress), strict=True
            ):
                self._results[key] = result
            return
        # the workers take whole patch sizes, the largest groups first, so that the sharing survives
        groups: dict[float, list[int]] = {}
        for i, key in enumerate(missing):
            groups.setdefault(key[2], []).append(i)
        order = sorted(groups.values(), key=len, reverse=True)
        done = 0
        with ProcessPoolExecutor(max_workers=min(self.workers, len(order))) as pool:
            futures = {
                pool.submit(_run_points, self.params, [points[i] for i in members], self.tolerance): members
                for members in order
            }
            for fut in as_completed(futures):
                for i, result in zip(futures[fut], fut.result(), strict=True):
                    self._results[missing[i]] = result
                done += len(futures[fut])
                if progress is not None:
                    progress(done, total)

    def result(self, mu: float, sigma_mpa: float, patch_mm: float) -> StudyResult:
        """The study result of one condition, computed now if not yet known."""
        key = _key(mu, sigma_mpa, patch_mm)
        if key not in self._results:
            self.compute([key])
        return self._results[key]

    def results(self, keys: Sequence[StudyKey]) -> list[StudyResult]:
        """Study results of several conditions, in order (missing ones computed in one go)."""
        self.compute(keys)
        return [self._results[_key(*k)] for k in keys]


def studies_for(params: ModelParams, studies: StudyCache | None) -> StudyCache:
    """``studies`` when it was computed for ``params``; a new 1000-sample cache when ``None``."""
    if studies is None:
        return StudyCache(params)
    if studies.params != params:
        raise InvalidParameterError("studies", "the study cache was computed with other model parameters")
    return studies


def homogeneous_analysis(params: ModelParams, mu: float = REFERENCE_MU) -> Analysis:
    """Equilibrium and modes of the homogeneous pad at ``mu`` (figure 2, the frequency targets)."""
    return analyse(params, mu=mu)


def homogeneous_sweep(params: ModelParams) -> Sweep:
    """Homogeneous friction sweep ``mu = 0.1, 0.11, ..., 1`` with its lock-in windows (figure 3)."""
    return sweep(params, mu_grid(*SWEEP_MU))


#: Step of the refined friction grid of figure 3 near each lock-in edge.
FIG3_DETAIL_STEP = 2e-4
#: Half-width of that refined grid around each edge.
FIG3_DETAIL_HALF_WIDTH = 0.01


def figure3_sweep(params: ModelParams, coarse: Sweep) -> Sweep:
    """The homogeneous sweep of figure 3: the 0.01 grid, refined near every lock-in edge.

    Where two modes lock in the growth rate rises like a square root from the edge: on the
    0.01 grid alone its peak would be a triangle. The refined points resolve it.
    """
    mus = [coarse.mu]
    for w in coarse.lock_in:
        for edge in (w.mu_start, w.mu_end):
            lo, hi = max(SWEEP_MU[0], edge - FIG3_DETAIL_HALF_WIDTH), min(SWEEP_MU[1], edge + FIG3_DETAIL_HALF_WIDTH)
            mus.append(mu_grid(lo, hi, FIG3_DETAIL_STEP))
        mus.append(np.array([w.mu_start, w.mu_end]))
    grid = np.unique(np.round(np.concatenate(mus), 9))
    return sweep(params, grid)


def pressure_map(
    params: ModelParams, sigma_mpa: float, patch_mm: float, seed: int, mu: float = REFERENCE_MU
) -> Analysis:
    """Analysis of one seeded random field, with its full ``(nz, nx)`` pressure map.

    The field is the core's ``PatchField(sigma, patch, seed)``, the one
    ``squeal analyse --sigma-mpa S --patch-mm P --seed N`` uses.
    """
    field = PatchField(sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, seed=seed)
    return analyse(params, mu=mu, modulus_pa=resolve_field(params, field))
