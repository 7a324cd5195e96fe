"""Uncertainty propagation over design tolerances (spec section 16).

A :class:`UQSpec` gives a preset, fixed overrides, a distribution for each uncertain
input (any scalar parameter of spec sections 7, 10 and 12, ``mu``, and the random
field's ``sigma_mpa``, ``patch_mm``, ``correlation_mm``), the field and the quantity of
each sample. :class:`UQModel` is the model side: a vectorised function of a batch of
samples (their inputs and the indices of their random fields) that draws the fields
with the study engine's samplers and seed rules (spec section 6: the field of index
``i`` is sample ``i`` of a study with the run's seed), forms the column stiffnesses and
solves the statics and the modes of the whole batch at once, each sample with its own
parameters. :func:`run_uq` runs one method on it; the estimators come from OpenTURNS
(subset simulation, functional chaos) and SALib (Sobol' indices), the optional
``uq`` extra.

The per-sample solver is the study engine's (``squeal_model.contact``: its run sums,
active-set updates, consistency checks and exact fallback) with the support terms, the
load, the friction arm and the column positions of each sample; column positions are
written ``x_j = c + L xi_j`` with a fixed ``xi`` when the pad's offset or length vary.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ._streams import RNG_BLOCK, block_generator
from ._threads import Threads, run_split, study_threads
from .contact import _active_runs, _consistent, _mean_field_run, _RunSums, _solve, solve_equilibrium_batch
from .correlated import CorrelatedSampler, validate_correlated
from .errors import CancelledError, EquilibriumError, InvalidParameterError, SquealError
from .fields import TRUNCATION, PatchSampler, validate_random_field
from .modes import DEFAULT_INSTABILITY_TOLERANCE, validate_tolerance
from .montecarlo import StudyPoint, wilson_interval
from .params import _ON_BOUNDARY, ModelParams, make_params

__all__ = [
    "FIELD_INPUTS",
    "METHODS",
    "QUANTITIES",
    "FieldOptions",
    "UQModel",
    "UQOutput",
    "UQResult",
    "UQSpec",
    "UQUnavailableError",
    "parse_spec",
    "run_uq",
    "uncertain_names",
]

METHODS = ("mc", "qmc", "sobol", "subset", "pce")
QUANTITIES = ("unstable", "max_growth_rate", "peak_disc_velocity")
#: Inputs of the random field (interface units, as a study point gives them).
FIELD_INPUTS = ("sigma_mpa", "patch_mm", "correlation_mm")
_MAX_SAMPLES = 10_000_000
#: Samples per vectorised batch of the model function (bounds its memory; does not change a result).
_CHUNK = 4096
#: Rows per block of the input draws and of the quantile functions (bounds their temporaries: OpenTURNS
#: copies of whole columns took gigabytes for millions of runs; does not change a result).
_DRAW_BLOCK = 65_536
#: Spawn keys of the input draws and the bootstrap (field blocks use ``(block,)`` with block < 2**32).
_INPUT_KEY = 2**40
_BOOTSTRAP_KEY = 2**40 + 1
_SURROGATE_KEY = 2**40 + 2
_DEFAULT_AUDIBLE = 1e-3
#: Growth rate (1/s) above which the surrogate of ``unstable`` counts a point unstable (the model's own
#: criterion, ``a > 1e-6 |s|``, is 0.03 1/s at 4.3 kHz: below a polynomial's error).
_SURROGATE_UNSTABLE = 1.0
#: OpenTURNS keeps one random generator per process: runs that use it take turns.
_OT_LOCK = threading.Lock()

# valid ranges of the uncertain scalars: (lower, lower inclusive, upper, upper inclusive)
_POSITIVE = (0.0, False, math.inf, False)
_NON_NEGATIVE = (0.0, True, math.inf, False)
_ANY = (-math.inf, False, math.inf, False)
_RATIO = (0.0, True, 1.0, False)


def _ranges() -> dict[str, tuple[float, bool, float, bool]]:
    from . import params as p

    out: dict[str, tuple[float, bool, float, bool]] = {}
    for name in ModelParams.names():
        if name in ("nx", "nz"):
            continue
        if name in p._POSITIVE:
            out[name] = _POSITIVE
        elif name in (*p._NON_NEGATIVE, *p._GEOMETRY_LENGTHS):
            out[name] = _NON_NEGATIVE
        elif name in p._DAMPING_RATIOS:
            out[name] = _RATIO
        else:
            out[name] = _ANY
    out["mu"] = _NON_NEGATIVE
    out["sigma_mpa"] = _NON_NEGATIVE
    out["patch_mm"] = _POSITIVE
    out["correlation_mm"] = (1e-6, True, 1e6, True)  # the correlated sampler's 1 nm .. 1 km
    return out


_RANGES = _ranges()


class UQUnavailableError(SquealError, RuntimeError):
    """A quantity or method needs a part that this installation does not have."""


def _range_text(name: str) -> str:
    lo, lo_in, hi, hi_in = _RANGES[name]
    left = "[" if lo_in else "("
    right = "]" if hi_in else ")"
    return f"{left}{lo:g}, {hi:g}{right}"


def _inside(name: str, value: float) -> bool:
    lo, lo_in, hi, hi_in = _RANGES[name]
    above = value >= lo if lo_in else value > lo
    below = value <= hi if hi_in else value < hi
    return above and below


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Uniform(_Dist):
    """Uniform on ``[low, high]``."""

    dist: Literal["uniform"]
    low: float
    high: float


class _MeanStd(_Dist):
    """A law given by its mean and standard deviation, optionally truncated to ``[low, high]``."""

    dist: str  # each law narrows it to its name (kept first: the fields' order is the JSON's)
    mean: float
    std: float
    low: float | None = None
    high: float | None = None


class Normal(_MeanStd):
    """Normal ``N(mean, std^2)``, optionally truncated to ``[low, high]``."""

    dist: Literal["normal"]


class LogNormal(_MeanStd):
    """Lognormal of the given mean and standard deviation, optionally truncated to ``[low, high]``."""

    dist: Literal["lognormal"]


class Triangular(_Dist):
    """Triangular on ``[low, high]`` with its mode."""

    dist: Literal["triangular"]
    low: float
    mode: float
    high: float


Distribution = Annotated[Uniform | Normal | LogNormal | Triangular, Field(discriminator="dist")]


class FieldOptions(BaseModel):
    """The random field of every sample (a study point's field options, spec sections 5 and 11).

    ``sigma_mpa = 0`` is the homogeneous pad. A patch field needs ``patch_mm``; a
    correlated field ``kernel`` and ``correlation_mm``.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    sigma_mpa: float = 0.0
    patch_mm: float | None = None
    kernel: Literal["exponential", "squared-exponential"] | None = None
    correlation_mm: float | None = None
    marginal: Literal["truncnormal", "lognormal"] = "truncnormal"


class UQSpec(BaseModel):
    """The input description of an uncertainty propagation (JSON or Python).

    ``params`` are fixed overrides of the preset (SI names of spec section 7, 10, 12,
    plus ``mu``); ``inputs`` map uncertain names to distributions; ``field`` is the
    random field of each sample; ``quantity`` and ``threshold`` define the event
    whose probability is estimated (``unstable``: the probability of instability, no
    threshold; ``max_growth_rate``: largest growth rate above ``threshold`` 1/s;
    ``peak_disc_velocity``: saturated peak disc velocity above ``threshold`` m/s,
    default 1e-3, each sample's transient run to its first peak or ``transient_max_ms``
    from its equilibrium plus ``perturbation_m``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    preset: str = "paper"
    params: dict[str, int | float] = Field(default_factory=dict)  # int first: nx, nz stay whole numbers
    inputs: dict[str, Distribution] = Field(default_factory=dict)
    field: FieldOptions = Field(default_factory=FieldOptions)
    quantity: Literal["unstable", "max_growth_rate", "peak_disc_velocity"] = "unstable"
    threshold: float | None = None
    tolerance: float = DEFAULT_INSTABILITY_TOLERANCE
    #: ``peak_disc_velocity``: each sample's transient runs to its first peak or this long (ms).
    transient_max_ms: float = 200.0
    #: ``peak_disc_velocity``: the disc displacement added to the equilibrium at ``t = 0`` (m).
    perturbation_m: float = 1e-9


def parse_spec(data: Mapping[str, Any] | UQSpec) -> UQSpec:
    """A validated :class:`UQSpec` from a mapping (JSON), or the spec itself.

    Raises
    ------
    InvalidParameterError
        A malformed description (names the first problem).
    """
    if isinstance(data, UQSpec):
        return data
    try:
        return UQSpec.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(p) for p in err["loc"]) or "spec"
        raise InvalidParameterError(where, f"{err['msg']} (in the uncertainty description)") from None


def uncertain_names(spec: UQSpec) -> tuple[str, ...]:
    """The uncertain inputs in a fixed order (the order of the description)."""
    return tuple(spec.inputs)


# ---------------------------------------------------------------------------------------------
# distributions


def _check_distribution(name: str, d: Uniform | Normal | LogNormal | Triangular) -> None:
    """Impossible bounds, and bounded supports outside the parameter's valid range."""
    values = [v for v in d.model_dump().values() if isinstance(v, float)]
    if not all(math.isfinite(v) for v in values):
        raise InvalidParameterError(name, f"the {d.dist} distribution's numbers must be finite")
    lo: float | None
    hi: float | None
    if isinstance(d, Uniform):
        if not d.low < d.high:
            raise InvalidParameterError(name, f"uniform needs low < high, got low {d.low:g}, high {d.high:g}")
        lo, hi = d.low, d.high
    elif isinstance(d, Triangular):
        if not (d.low <= d.mode <= d.high and d.low < d.high):
            raise InvalidParameterError(
                name, f"triangular needs low <= mode <= high and low < high, got {d.low:g}, {d.mode:g}, {d.high:g}"
            )
        lo, hi = d.low, d.high
    else:
        if not d.std > 0:
            raise InvalidParameterError(name, f"{d.dist} needs a positive std, got {d.std:g}")
        if isinstance(d, LogNormal) and not d.mean > 0:
            raise InvalidParameterError(name, f"lognormal needs a positive mean, got {d.mean:g}")
        lo, hi = d.low, d.high
        if lo is not None and hi is not None and not lo < hi:
            raise InvalidParameterError(name, f"{d.dist} truncation needs low < high, got {lo:g}, {hi:g}")
        if isinstance(d, Normal):
            for bound, side in ((lo, "low"), (hi, "high")):
                # a truncation that keeps (almost) nothing of the law
                if bound is not None and abs(bound - d.mean) > 30 * d.std:
                    raise InvalidParameterError(
                        name, f"normal truncation {side} {bound:g} lies more than 30 std from the mean"
                    )
            if (lo is not None and lo - d.mean > 8 * d.std) or (hi is not None and d.mean - hi > 8 * d.std):
                raise InvalidParameterError(name, "normal truncation keeps a range of probability below 1e-15")
        if isinstance(d, LogNormal):
            lo = 0.0 if lo is None else lo
    for bound in (lo, hi):
        if bound is not None and not _inside(name, bound) and not _edge_ok(name, bound, d):
            raise InvalidParameterError(
                name, f"the {d.dist} distribution reaches {bound:g}, outside the valid range {_range_text(name)}"
            )


def _edge_ok(name: str, bound: float, d: Uniform | Normal | LogNormal | Triangular) -> bool:
    """An open end of the valid range may be a bound of a continuous law (never drawn exactly)."""
    lo, _, hi, _ = _RANGES[name]
    if bound == lo and bound == (d.low if not isinstance(d, LogNormal) else 0.0):
        return not isinstance(d, Triangular) or d.mode > bound
    if bound == hi and bound == getattr(d, "high", None):
        return not isinstance(d, Triangular) or d.mode < bound
    return False


def _ot() -> Any:
    try:
        import openturns as ot
    except ImportError:  # pragma: no cover - depends on the installation
        raise UQUnavailableError("uncertainty propagation needs OpenTURNS: pip install 'squeal[uq]'") from None
    return ot


def _ot_marginal(d: Uniform | Normal | LogNormal | Triangular) -> Any:
    ot = _ot()
    if isinstance(d, Uniform):
        return ot.Uniform(d.low, d.high)
    if isinstance(d, Triangular):
        return ot.Triangular(d.low, d.mode, d.high)
    base = (
        ot.Normal(d.mean, d.std) if isinstance(d, Normal) else ot.LogNormalMuSigma(d.mean, d.std, 0.0).getDistribution()
    )
    if d.low is None and d.high is None:
        return base
    if d.low is not None and d.high is not None:
        return ot.TruncatedDistribution(base, d.low, d.high)
    if d.low is not None:
        return ot.TruncatedDistribution(base, d.low, ot.TruncatedDistribution.LOWER)
    return ot.TruncatedDistribution(base, d.high, ot.TruncatedDistribution.UPPER)


# ---------------------------------------------------------------------------------------------
# the model function


@dataclass(frozen=True, slots=True)
class UQOutput:
    """Per-sample results of a batch of the model function.

    Attributes
    ----------
    unstable
        ``(n,)`` whether any mode is unstable (spec section 4).
    max_growth_rate
        ``(n,)`` the largest growth rate of the three modes (1/s, signed).
    margin
        ``(n,)`` the instability margin (1/s): ``max_k (a_k - tol |s_k|)`` where the sample is
        unstable (then positive); else minus the distance to coalescence of the undamped
        eigenvalues ``l`` of ``M^-1 K``, ``|prod_(i<j) (l_i - l_j)^2|^(1/12)`` (rad/s), or, when
        they have coalesced and damping keeps the sample stable, ``max_k (a_k - tol |s_k|)``
        (negative). Positive exactly when the sample is unstable; the rare-event and
        surrogate methods follow it.
    peak_disc_velocity
        ``(n,)`` saturated peak disc velocity (m/s, of the nonlinear transient) when asked for, else ``None``.
    """

    unstable: np.ndarray
    max_growth_rate: np.ndarray
    margin: np.ndarray
    peak_disc_velocity: np.ndarray | None = None
    saturated: np.ndarray | None = None


class UQModel:
    """The vectorised model of a :class:`UQSpec`: inputs and field indices of a batch -> quantities.

    Building it checks the whole description (names, bounds, the fixed parameters and
    the field) before any work.

    Parameters
    ----------
    spec
        The description (a :class:`UQSpec` or its JSON mapping).
    seed
        The seed of the random fields (spec section 6).
    threads
        Threads of a batch (the field draws and the eigenvalues; the statics on the
        calling thread). Does not change a result.
    """

    def __init__(self, spec: UQSpec | Mapping[str, Any], *, seed: int = 0, threads: int = 2) -> None:
        self.spec = spec = parse_spec(spec)
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise InvalidParameterError("seed", f"must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        self.threads = max(1, int(threads))
        self.tolerance = validate_tolerance(spec.tolerance)
        fixed = dict(spec.params)
        mu = fixed.pop("mu", 0.3)
        self.base = make_params(spec.preset, fixed)
        if not _inside("mu", mu):
            raise InvalidParameterError("mu", f"must be in {_range_text('mu')}, got {mu:g}")
        self.names = uncertain_names(spec)
        for name, d in spec.inputs.items():
            if name in ("nx", "nz"):
                raise InvalidParameterError(name, "the spring grid is a whole number and cannot be uncertain")
            if name not in _RANGES:
                known = ", ".join(sorted(_RANGES))
                raise InvalidParameterError(name, f"unknown uncertain input; known: {known}")
            if name in spec.params:
                raise InvalidParameterError(name, "is both fixed (params) and uncertain (inputs); give it once")
            _check_distribution(name, d)
        f = spec.field
        self.nominal: dict[str, float] = {**self.base.to_dict(), "mu": float(mu)}
        self.nominal["sigma_mpa"] = f.sigma_mpa
        self.nominal["patch_mm"] = f.patch_mm if f.patch_mm is not None else math.nan
        self.nominal["correlation_mm"] = f.correlation_mm if f.correlation_mm is not None else math.nan
        self.random_field = f.sigma_mpa > 0 or "sigma_mpa" in spec.inputs
        self._check_field()
        if spec.quantity == "unstable" and spec.threshold is not None:
            raise InvalidParameterError("threshold", "the quantity 'unstable' has no threshold (it is 0 or 1)")
        if spec.quantity == "max_growth_rate" and spec.threshold is None:
            raise InvalidParameterError("threshold", "give the growth rate (1/s) whose exceedance is the event")
        if spec.threshold is not None and not math.isfinite(spec.threshold):
            raise InvalidParameterError("threshold", f"must be finite, got {spec.threshold}")
        self.threshold = (
            spec.threshold
            if spec.threshold is not None
            else (_DEFAULT_AUDIBLE if spec.quantity == "peak_disc_velocity" else 0.5)
        )
        if spec.quantity == "peak_disc_velocity":
            _transient_parts()  # a clear error now, before any work
            if not (math.isfinite(spec.transient_max_ms) and 0 < spec.transient_max_ms <= 10_000):
                raise InvalidParameterError(
                    "transient_max_ms", f"must be in (0, 10000] ms, got {spec.transient_max_ms}"
                )
            if not (math.isfinite(spec.perturbation_m) and spec.perturbation_m > 0):
                raise InvalidParameterError(
                    "perturbation_m", f"must be a positive length (m), got {spec.perturbation_m}"
                )
        # draws of the nominal field (the reference of the linear scalings of E0, sigma, t)
        self._samplers: dict[tuple[float, float], PatchSampler | CorrelatedSampler] = {}

    # -- checks --------------------------------------------------------------------------
    def _check_field(self) -> None:
        f, inputs = self.spec.field, self.spec.inputs
        if f.sigma_mpa < 0 or not math.isfinite(f.sigma_mpa):
            raise InvalidParameterError("field.sigma_mpa", f"must be a finite number >= 0, got {f.sigma_mpa:g}")
        correlated = f.kernel is not None
        if "patch_mm" in inputs and correlated:
            raise InvalidParameterError("patch_mm", "a correlated field has no patch size")
        if "correlation_mm" in inputs and not correlated:
            raise InvalidParameterError("correlation_mm", "give field.kernel to make the field correlated")
        if not self.random_field:
            for name in ("patch_mm", "correlation_mm"):
                if name in inputs:
                    raise InvalidParameterError(name, "the field is homogeneous (sigma_mpa 0): give it a sigma")
            return
        if correlated:
            if f.patch_mm is not None:
                raise InvalidParameterError("field.patch_mm", "give a patch size or a kernel, not both")
            if f.correlation_mm is None and "correlation_mm" not in inputs:
                raise InvalidParameterError("field.correlation_mm", f"the {f.kernel} kernel needs a correlation length")
        elif f.patch_mm is None and "patch_mm" not in inputs:
            raise InvalidParameterError("field.patch_mm", "a random field needs a patch size (or a kernel)")
        geometry = {"pad_length_m", "pad_width_m"} & set(inputs)
        if geometry:
            raise InvalidParameterError(
                sorted(geometry)[0], "the pad's size cannot be uncertain together with a random field (its layout)"
            )
        if f.marginal == "lognormal" and {"young_modulus_pa", "sigma_mpa"} & set(inputs):
            raise InvalidParameterError(
                "field.marginal", "a lognormal field's E0 and sigma must be fixed (it is not linear in them)"
            )
        # the fixed parts of the field, checked as a study point would check them
        if "sigma_mpa" not in inputs and not {"patch_mm", "correlation_mm", "young_modulus_pa"} & set(inputs):
            self._point(f.sigma_mpa, f.patch_mm, f.correlation_mm).validate(self.base)

    def _point(self, sigma_mpa: float, patch_mm: float | None, correlation_mm: float | None) -> StudyPoint:
        f = self.spec.field
        return StudyPoint(
            mu=0.3,
            sigma_pa=sigma_mpa * 1e6,
            patch_m=None if patch_mm is None else patch_mm * 1e-3,
            n_samples=1,
            seed=self.seed,
            kernel=f.kernel,
            correlation_m=None if correlation_mm is None else correlation_mm * 1e-3,
            marginal=f.marginal,
        )

    # -- distributions -------------------------------------------------------------------
    def distribution(self) -> Any:
        """The joint OpenTURNS distribution of the uncertain inputs (independent marginals)."""
        ot = _ot()
        marginals = [_ot_marginal(self.spec.inputs[n]) for n in self.names]
        joint = ot.JointDistribution(marginals)
        joint.setDescription(list(self.names))
        return joint

    def transform(self, u: np.ndarray, *, out: np.ndarray | None = None) -> np.ndarray:
        """Inputs ``(n, d)`` from uniforms ``(n, d)`` on ``(0, 1)`` (each marginal's quantile function).

        The quantile functions run over blocks of rows, so their temporaries (OpenTURNS copies
        each column it is given, and its result) do not grow with ``n``; elementwise, the numbers
        are those of whole columns. ``out`` (may be ``u`` itself) receives the inputs.
        """
        ot = _ot()
        u = np.atleast_2d(np.asarray(u, dtype=float))
        if out is None:
            out = np.empty_like(u)
        elif out.shape != u.shape:
            raise InvalidParameterError("out", f"expected shape {u.shape}, got {out.shape}")
        marginals = [_ot_marginal(self.spec.inputs[name]) for name in self.names]
        try:
            for a in range(0, u.shape[0], _DRAW_BLOCK):
                b = min(u.shape[0], a + _DRAW_BLOCK)
                for j, marginal in enumerate(marginals):
                    # the column goes in as a Sample: ot.Point(array) keeps a Python float object per
                    # element for ever (32 bytes each: 1.3 GB for 3 million runs of 14 inputs)
                    column = ot.Sample(u[a:b, j : j + 1]).asPoint()  # read before out (may be u) is written
                    out[a:b, j] = np.asarray(marginal.computeQuantile(column)).ravel()
        except RuntimeError as exc:  # OpenTURNS reports a failed C++ allocation as a RuntimeError
            if "bad_alloc" in str(exc):
                raise MemoryError(f"the inputs of {u.shape[0]} runs did not fit in memory") from exc
            raise
        return out

    # -- the model -----------------------------------------------------------------------
    def _columns(self, values: dict[str, np.ndarray], field_ids: np.ndarray, threads: Threads | None) -> np.ndarray:
        """Column stiffnesses ``(n, nx)`` of each sample (before chamfers and slots)."""
        p = self.base
        n = field_ids.size
        e0, t = values["young_modulus_pa"], values["pad_thickness_m"]
        dx = values["pad_length_m"] / p.nx
        k_h = e0 * dx * values["pad_width_m"] / t  # the homogeneous column stiffness
        if not self.random_field:
            k = np.empty((p.nx, n)).T
            k[:] = k_h[:, None]
            return k
        f = self.spec.field
        varying = [name for name in ("patch_mm", "correlation_mm") if name in self.spec.inputs]
        sigma = values["sigma_mpa"] * 1e6
        scaled = bool({"young_modulus_pa", "pad_thickness_m", "sigma_mpa"} & set(self.spec.inputs))
        if varying:
            key = varying[0]
            groups: dict[float, list[int]] = {}
            for i, v in enumerate(values[key].tolist()):
                groups.setdefault(v, []).append(i)
            k = np.empty((p.nx, n)).T
            for v, rows in groups.items():
                idx = np.array(rows)
                patch = v if key == "patch_mm" else f.patch_mm
                corr = v if key == "correlation_mm" else f.correlation_mm
                k[idx] = self._field_columns(patch, corr, field_ids[idx], threads)
        else:
            k = self._field_columns(f.patch_mm, f.correlation_mm, field_ids, threads)
        if scaled:
            # E = E0 + sigma Z is linear in E0 and sigma, and k in 1/t: scale the reference draw's
            # homogeneous part and its fluctuation (reference: the base E0 and t, sigma_ref)
            ref_h = p.homogeneous_column_stiffness_n_per_m
            a = (e0 / p.young_modulus_pa) * (p.pad_thickness_m / t)
            b = (sigma / self._sigma_ref()) * (p.pad_thickness_m / t)
            k -= ref_h  # in place (k is this batch's own array): a k_h + b (k - k_h)
            k *= b[:, None]
            k += (a * ref_h)[:, None]
        return k

    def _sigma_ref(self) -> float:
        """The sigma of the reference draws (Pa): the fixed one, or a valid one when sigma is uncertain."""
        if "sigma_mpa" in self.spec.inputs:
            return self.base.young_modulus_pa / 100.0
        return self.spec.field.sigma_mpa * 1e6

    def _sampler(self, patch_mm: float | None, correlation_mm: float | None) -> PatchSampler | CorrelatedSampler:
        key = (math.nan if patch_mm is None else patch_mm, math.nan if correlation_mm is None else correlation_mm)
        sampler = self._samplers.get(key)
        if sampler is None:
            point = self._point(self._sigma_ref() / 1e6, patch_mm, correlation_mm)
            point.validate(self.base)
            sampler = point.sampler(self.base, threads=self.threads)
            if len(self._samplers) < 64:  # fields of an uncertain patch size are not worth keeping
                self._samplers[key] = sampler
        return sampler

    def _field_columns(
        self, patch_mm: float | None, correlation_mm: float | None, ids: np.ndarray, threads: Threads | None
    ) -> np.ndarray:
        """Column stiffnesses ``(m, nx)`` of the study samples ``ids`` (spec section 6's streams)."""
        sampler = self._sampler(patch_mm, correlation_mm)
        nx = self.base.nx
        out = np.empty((nx, ids.size)).T
        blocks = np.unique(ids // RNG_BLOCK)
        if isinstance(sampler, CorrelatedSampler):
            for b in blocks.tolist():
                rows = np.flatnonzero(ids // RNG_BLOCK == b)
                lo, hi = int(ids[rows].min()), int(ids[rows].max()) + 1
                out[rows] = sampler.columns(self.seed, lo, hi, threads=threads)[ids[rows] - lo]
            return out
        assert isinstance(sampler, PatchSampler)
        first, last = int(ids[0]), int(ids[-1]) + 1
        contiguous = bool(last - first == ids.size and (np.diff(ids) == 1).all())

        def draw(a: int, b: int) -> None:
            scratch = np.empty((RNG_BLOCK, sampler.n_normal + sampler.n_truncated))
            for blk in blocks[a:b].tolist():
                z, t = sampler.draw_normals(block_generator(self.seed, blk), RNG_BLOCK, out=scratch)
                if contiguous:  # consecutive samples (the usual case): slices, sums formed in the scratch
                    lo, hi = max(first, blk * RNG_BLOCK), min(last, (blk + 1) * RNG_BLOCK)
                    b0 = blk * RNG_BLOCK
                    G = sampler.group_sums(z[lo - b0 : hi - b0], t[lo - b0 : hi - b0], overwrite=True)
                    sampler.columns_from_sums(G, out=out[lo - first : hi - first])
                    continue
                rows = np.flatnonzero(ids // RNG_BLOCK == blk)
                local = ids[rows] - blk * RNG_BLOCK
                G = sampler.group_sums(z[local], t[local])
                out[rows] = sampler.columns_from_sums(G)

        if threads is None:
            draw(0, blocks.size)
        else:
            threads.map(draw, blocks.size, minimum=1)
        return out

    def values(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Every scalar of every sample: the uncertain columns of ``X``, the fixed values broadcast."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != len(self.names):
            raise InvalidParameterError("inputs", f"expected {len(self.names)} columns, got {X.shape[1]}")
        n = X.shape[0]
        out = {name: np.full(n, float(v)) for name, v in self.nominal.items() if name not in ("nx", "nz")}
        for j, name in enumerate(self.names):
            out[name] = X[:, j].copy()
        return out

    def check_draws(self, X: np.ndarray) -> None:
        """Reject draws that leave a parameter's valid range (before any work on them).

        The rows are checked in blocks of the evaluation's batch size: the memory this takes does not
        grow with the number of samples (every parameter of every sample, and the springs of every
        column, for millions of samples at once, took gigabytes).
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        if X.shape[1] != len(self.names):
            raise InvalidParameterError("inputs", f"expected {len(self.names)} columns, got {X.shape[1]}")
        for a in range(0, X.shape[0], _CHUNK):
            self._check_block(X[a : a + _CHUNK], a)
        f = self.spec.field
        for name in ("patch_mm", "correlation_mm"):
            if name in self.names:
                for value in np.unique(X[:, self.names.index(name)]).tolist():
                    if name == "patch_mm":
                        validate_random_field(self.base, 0.0, value * 1e-3)
                    else:
                        assert f.kernel is not None
                        validate_correlated(self.base, 0.0, f.kernel, value * 1e-3, f.marginal)

    def _check_block(self, X: np.ndarray, first: int) -> None:
        """:meth:`check_draws` of the rows ``first, first + 1, ...`` in ``X``."""
        v = self.values(X)
        for name in self.names:
            col = v[name]
            lo, lo_in, hi, hi_in = _RANGES[name]
            ok = np.isfinite(col) & ((col >= lo) if lo_in else (col > lo)) & ((col <= hi) if hi_in else (col < hi))
            if not ok.all():
                i = int(np.flatnonzero(~ok)[0])
                raise InvalidParameterError(
                    name, f"sample {first + i} draws {col[i]:g}, outside the valid range {_range_text(name)}"
                )
        L = v["pad_length_m"]
        bad = np.abs(v["pad_offset_m"]) > L
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidParameterError(
                "pad_offset_m", f"sample {first + i}: |pad_offset_m| exceeds the pad length {L[i]:g} m"
            )
        if ((v["support_stiffness_1_n_per_m"] + v["support_stiffness_2_n_per_m"]) <= 0).any():
            raise InvalidParameterError("support_stiffness_1_n_per_m", "a sample has both supports without stiffness")
        if not self._springs(v).any(axis=1).all():
            raise InvalidParameterError("chamfer_leading_m", "a sample's chamfers and slot remove every column")
        if self.random_field and self.spec.field.marginal == "truncnormal":
            neg = v["young_modulus_pa"] - TRUNCATION * v["sigma_mpa"] * 1e6 < 0
            if neg.any():
                i = int(np.flatnonzero(neg)[0])
                raise InvalidParameterError(
                    "sigma_mpa", f"sample {first + i}: E0 - 3 sigma is negative (sigma {v['sigma_mpa'][i]:g} MPa)"
                )

    def valid_rows(self, X: np.ndarray) -> np.ndarray:
        """``(n,)`` whether each row's inputs lie in their parameters' valid ranges (see :meth:`check_draws`)."""
        v = self.values(X)
        ok = np.ones(X.shape[0], dtype=bool)
        for name in self.names:
            col = v[name]
            lo, lo_in, hi, hi_in = _RANGES[name]
            ok &= np.isfinite(col) & ((col >= lo) if lo_in else (col > lo)) & ((col <= hi) if hi_in else (col < hi))
        ok &= np.abs(v["pad_offset_m"]) <= v["pad_length_m"]
        ok &= (v["support_stiffness_1_n_per_m"] + v["support_stiffness_2_n_per_m"]) > 0
        ok &= self._springs(v).any(axis=1)
        return ok

    def _springs(self, v: dict[str, np.ndarray]) -> np.ndarray:
        """``(n, nx)`` whether each column of each sample carries springs (spec section 12).

        :attr:`ModelParams.spring_columns` of each sample, for all samples at once: in units of
        the column width, a centre on a chamfer or slot boundary keeps its springs.
        """
        nx = self.base.nx
        dx = (v["pad_length_m"] / nx)[:, None]
        s = np.arange(nx) + 0.5  # column centres from the leading edge (columns)
        removed = s < v["chamfer_leading_m"][:, None] / dx - _ON_BOUNDARY
        removed |= nx - s < v["chamfer_trailing_m"][:, None] / dx - _ON_BOUNDARY
        removed |= (
            np.abs(s - nx / 2 - v["slot_position_m"][:, None] / dx)
            < v["slot_width_m"][:, None] / (2 * dx) - _ON_BOUNDARY
        )
        springs: np.ndarray = ~removed
        return springs

    def evaluate(
        self,
        X: np.ndarray,
        field_ids: np.ndarray | None = None,
        *,
        transient: bool | None = None,
        progress: Callable[[int, int], None] | None = None,
        cancelled: Callable[[], bool] | None = None,
    ) -> UQOutput:
        """The quantities of samples with inputs ``X`` (``(n, d)``, in :attr:`names` order).

        ``field_ids[i]`` is the index of sample ``i``'s random field (default ``0..n-1``):
        sample ``field_ids[i]`` of a study with this model's seed. A sample's result does
        not depend on the batch it is computed in, nor on the number of threads.
        """
        X = np.atleast_2d(np.asarray(X, dtype=float))
        n = X.shape[0]
        ids = np.arange(n) if field_ids is None else np.asarray(field_ids, dtype=np.int64)
        if ids.shape != (n,) or (ids < 0).any():
            raise InvalidParameterError("field_ids", "one non-negative field index per sample")
        self.check_draws(X)
        want_peak = self.spec.quantity == "peak_disc_velocity" if transient is None else transient
        parts: list[UQOutput] = []
        with study_threads(self.threads) as threads:
            for a in range(0, n, _CHUNK):
                if cancelled is not None and cancelled():
                    raise CancelledError(f"uncertainty propagation cancelled after {a} of {n} samples")
                b = min(n, a + _CHUNK)
                parts.append(self._batch(X[a:b], ids[a:b], threads, want_peak))
                if progress is not None:
                    progress(b, n)
        return _joined(parts)

    def _batch(self, X: np.ndarray, ids: np.ndarray, threads: Threads | None, want_peak: bool) -> UQOutput:
        v = self.values(X)
        k = self._columns(v, ids, threads)
        if self._geometry_varies(("chamfer_leading_m", "chamfer_trailing_m", "slot_width_m", "slot_position_m")):
            k = np.asfortranarray(k * self._springs(v))
        elif self.base.has_removed_columns:
            k = np.asfortranarray(k * self.base.spring_columns)
        K, q = _equilibria(self, v, k)
        growth, margin, unstable = _modes(v, K, self.base.nx, self.tolerance, threads)
        peak = saturated = None
        if want_peak:
            peak, saturated = _peak_velocities(self, v, k, q, threads)
        return UQOutput(
            unstable=unstable, max_growth_rate=growth, margin=margin, peak_disc_velocity=peak, saturated=saturated
        )

    def _geometry_varies(self, names: tuple[str, ...]) -> bool:
        return bool(set(names) & set(self.names)) or ("pad_length_m" in self.names and self.base.has_removed_columns)

    def params_of(self, X: np.ndarray, i: int) -> ModelParams:
        """The model parameters of sample ``i`` of ``X`` (for a one-sample check against the study engine)."""
        v = self.values(X)
        return self.base.replace(
            **{name: float(v[name][i]) for name in ModelParams.names() if name not in ("nx", "nz")}
        )

    def quantity(self, out: UQOutput) -> np.ndarray:
        """The spec's quantity of each sample (``unstable`` as 0/1)."""
        if self.spec.quantity == "unstable":
            return out.unstable.astype(float)
        if self.spec.quantity == "max_growth_rate":
            return out.max_growth_rate
        assert out.peak_disc_velocity is not None
        return out.peak_disc_velocity

    def event(self, out: UQOutput) -> np.ndarray:
        """Whether each sample is in the event (unstable, or the quantity above the threshold)."""
        if self.spec.quantity == "unstable":
            return out.unstable
        event: np.ndarray = self.quantity(out) > self.threshold
        return event

    def performance(self, out: UQOutput) -> np.ndarray:
        """A continuous function whose exceedance of :meth:`performance_threshold` is the event.

        ``unstable``: the margin (event: > 0). The other quantities: the quantity where the
        sample is unstable, else the margin (negative): with a threshold > 0 the event is
        "unstable and the quantity above the threshold", and the function still grows
        towards the instability where the quantity itself is flat (0 for every stable
        undamped sample).
        """
        if self.spec.quantity == "unstable":
            return out.margin
        value = self.quantity(out)
        perf: np.ndarray = np.where(out.unstable, value, out.margin)
        return perf

    def performance_threshold(self) -> float:
        """The threshold of :meth:`performance`."""
        return 0.0 if self.spec.quantity == "unstable" else float(self.threshold)

    def surrogate_target(self, out: UQOutput) -> np.ndarray:
        """What the surrogate learns: the largest growth rate for ``unstable``, else the quantity."""
        return out.max_growth_rate if self.spec.quantity == "unstable" else self.quantity(out)


def _transient_parts() -> tuple[Any, Any]:
    """``TransientSystem`` and ``saturation`` of :mod:`squeal_model.transient` (the nonlinear transient)."""
    try:
        from .transient import TransientSystem, saturation
    except ImportError as exc:  # pragma: no cover - numba missing from the installation
        raise UQUnavailableError(
            f"peak_disc_velocity needs the nonlinear transient (squeal_model.transient): {exc}"
        ) from None
    return TransientSystem, saturation


def _peak_velocities(
    model: UQModel, v: dict[str, np.ndarray], k: np.ndarray, q: np.ndarray, threads: Threads | None
) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's saturated peak disc velocity (m/s) and whether it saturated within the duration.

    The transient of each sample starts from the equilibrium the batch solved (``q``) plus the
    spec's disc perturbation and runs to its first peak or ``transient_max_ms``, as a transient
    study's samples do; the samples share the threads (the compiled loop releases the GIL).
    """
    system_of, saturation = _transient_parts()
    n = k.shape[0]
    peak = np.empty(n)
    saturated = np.empty(n, dtype=bool)
    kk = np.ascontiguousarray(k)
    duration = model.spec.transient_max_ms * 1e-3

    def run(a: int, b: int) -> None:
        for i in range(a, b):
            r = saturation(
                system_of(_params_from_values(model.base, v, i), kk[i]),
                mu=float(v["mu"][i]),
                max_duration_s=duration,
                perturbation_m=model.spec.perturbation_m,
                q_eq=q[i],
            )
            peak[i] = r.peak_disc_velocity_m_per_s
            saturated[i] = r.saturated

    if threads is None:
        run(0, n)
    else:
        threads.map(run, n, minimum=1)
    return peak, saturated


def _joined(parts: list[UQOutput]) -> UQOutput:
    """One output of consecutive batches."""

    def cat(name: str) -> np.ndarray | None:
        arrays = [getattr(p, name) for p in parts]
        return None if arrays[0] is None else np.concatenate(arrays)

    unstable, growth, margin = cat("unstable"), cat("max_growth_rate"), cat("margin")
    assert unstable is not None and growth is not None and margin is not None
    return UQOutput(
        unstable=unstable,
        max_growth_rate=growth,
        margin=margin,
        peak_disc_velocity=cat("peak_disc_velocity"),
        saturated=cat("saturated"),
    )


def _support(v: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k1, k2 = v["support_stiffness_1_n_per_m"], v["support_stiffness_2_n_per_m"]
    half, c = v["support_spacing_m"] / 2, v["pad_offset_m"]
    x1, x2 = half - c, half + c
    return k1 + k2, k2 * x2 - k1 * x1, k1 * x1**2 + k2 * x2**2


def _equilibria(model: UQModel, v: dict[str, np.ndarray], k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness matrices ``(n, 3, 3)`` and displacements ``(n, 3)`` of the samples' equilibria.

    The study engine's active-set iteration (spec section 3) with each sample's own
    parameters: run sums over ``xi`` (``x_j = c + L xi_j``), the samples' load vectors
    and friction arms; a sample that does not settle, or whose run is not consistent, is
    solved by :func:`~squeal_model.contact.solve_equilibrium_batch` with its own parameters.
    """
    p = model.base
    n, nx = k.shape
    affine = bool({"pad_offset_m", "pad_length_m"} & set(model.names))
    if affine:
        xi = (np.arange(nx) + 0.5) / nx - 0.5
        c, L = v["pad_offset_m"], v["pad_length_m"]
    else:
        xi = p.column_x_m
    ks, ksx, ksxx = _support(v)
    u = v["support_displacement_m"]
    f = np.stack([np.zeros(n), -ks * u, -ksx * u], axis=1)
    muh = v["mu"] * v["friction_arm_m"]
    kd = v["disc_stiffness_n_per_m"]

    def assemble(rows: np.ndarray, S: np.ndarray) -> np.ndarray:
        s0, s1, s2 = S[:, 0], S[:, 1], S[:, 2]
        if affine:
            cr, Lr = c[rows], L[rows]
            s1, s2 = cr * s0 + Lr * S[:, 1], cr * cr * s0 + 2 * cr * Lr * S[:, 1] + Lr * Lr * S[:, 2]
        m = muh[rows]
        K = np.empty((rows.size, 3, 3))
        K[:, 0, 0] = kd[rows] + s0
        K[:, 0, 1] = -s0
        K[:, 0, 2] = -s1
        K[:, 1, 0] = -s0
        K[:, 1, 1] = ks[rows] + s0
        K[:, 1, 2] = ksx[rows] + s1
        K[:, 2, 0] = -(s1 + m * s0)
        K[:, 2, 1] = ksx[rows] + s1 + m * s0
        K[:, 2, 2] = ksxx[rows] + s2 + m * s1
        return K

    def local(rows: np.ndarray, q: np.ndarray) -> np.ndarray:
        """``q`` in the ``xi`` coordinates: ``delta_j = (y_d - y_p - c phi) - xi_j (L phi)``."""
        if not affine:
            return q
        out = np.zeros_like(q)
        out[:, 0] = q[:, 0] - q[:, 1] - c[rows] * q[:, 2]
        out[:, 2] = L[rows] * q[:, 2]
        return out

    start = np.zeros(n, dtype=np.int64)
    stop = np.full(n, nx, dtype=np.int64)
    if not affine:  # the first sample's mean-field run: a start that most samples keep (not their result)
        first = _params_from_values(p, v, 0)
        start[:], stop[:] = _mean_field_run(first, k.mean(axis=0), xi, float(v["mu"][0]), f[0])
    q = np.empty((n, 3))
    K_out = np.empty((n, 3, 3))
    pending = np.arange(n)
    sums = _RunSums(k, xi)
    for _ in range(60):
        S = sums.between(pending, start[pending], stop[pending])
        K = assemble(pending, S)
        qp, _singular = _solve(K, f[pending])
        q[pending], K_out[pending] = qp, K
        new_start, new_stop = _active_runs(local(pending, qp), xi)
        moved = (new_start != start[pending]) | (new_stop != stop[pending])
        start[pending], stop[pending] = new_start, new_stop
        pending = pending[moved]
        if pending.size == 0:
            break
    rows = np.arange(n)
    ok = _consistent(local(rows, q), xi, start, stop)
    ok[pending] = False
    _, singular = _solve(K_out, f)
    ok &= ~singular
    for i in np.flatnonzero(~ok).tolist():  # rare: the reference solver with the sample's own parameters
        params_i = _params_from_values(p, v, i)
        try:
            eq = solve_equilibrium_batch(params_i, k[i : i + 1], v["mu"][i])
        except EquilibriumError as exc:
            inputs = ", ".join(f"{nm} = {v[nm][i]:g}" for nm in model.names)
            raise type(exc)(f"sample with {inputs}: {exc}") from None
        s, e = int(eq.start[0]), int(eq.stop[0])
        S = sums.between(np.array([i]), np.array([s]), np.array([e]))
        K = assemble(np.array([i]), S)
        q[i : i + 1] = _solve(K, f[i : i + 1])[0]
        K_out[i] = K[0]
    return K_out, q


def _params_from_values(base: ModelParams, v: dict[str, np.ndarray], i: int) -> ModelParams:
    return base.replace(**{name: float(v[name][i]) for name in ModelParams.names() if name not in ("nx", "nz")})


def _modes(
    v: dict[str, np.ndarray], K: np.ndarray, nx: int, tol: float, threads: Threads | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest growth rate, instability margin and instability of each sample (spec sections 4 and 10)."""
    n = K.shape[0]
    m = np.stack([v["disc_mass_kg"], v["pad_mass_kg"], v["pad_inertia_kg_m2"]], axis=1)
    zeta = np.stack([v["disc_damping_ratio"], v["pad_damping_ratio"], v["tilt_damping_ratio"]], axis=1)
    damped = (zeta != 0).any(axis=1)
    omega = np.empty((n, 3))
    a = np.empty((n, 3))
    und = np.flatnonzero(~damped)
    lam_all = np.empty((n, 3), dtype=complex)  # eigenvalues of M^-1 K (the undamped problem)
    if und.size:
        A = K[und] / m[und, :, None]
        lam = np.concatenate(run_split(lambda s, e: np.linalg.eigvals(A[s:e]), A.shape[0], threads))
        lam_all[und] = lam
        root = np.sqrt(lam.astype(complex))
        om, ar = root.real, -root.imag
        omega[und], a[und] = om, np.where(om == 0.0, np.abs(ar), ar)
    dmp = np.flatnonzero(damped)
    if dmp.size:
        # c_d = 2 zeta_d sqrt(K_d M_d), c_p = 2 zeta_p sqrt((Ks + S0h) M_p), c_phi = 2 zeta_phi sqrt((Ksxx + S2h) J)
        ks, _, ksxx = _support(v)
        s0h, s2h = _homogeneous_sums(v, nx)
        stiff = np.stack([v["disc_stiffness_n_per_m"], ks + s0h, ksxx + s2h], axis=1)[dmp]
        C = 2.0 * zeta[dmp] * np.sqrt(stiff * m[dmp])
        md = m[dmp]
        S = np.zeros((dmp.size, 6, 6))
        S[:, 0, 3] = S[:, 1, 4] = S[:, 2, 5] = 1.0
        S[:, 3:, :3] = -K[dmp] / md[:, :, None]
        idx = np.arange(3)
        S[:, 3 + idx, 3 + idx] = -C / md
        s6 = np.concatenate(run_split(lambda s, e: np.linalg.eigvals(S[s:e]), dmp.size, threads))
        keep = np.lexsort((-s6.real, -s6.imag), axis=-1)[:, :3]
        s3 = np.take_along_axis(s6, keep, axis=-1)
        omega[dmp], a[dmp] = s3.imag, s3.real
        Ad = K[dmp] / m[dmp, :, None]
        lam_all[dmp] = np.concatenate(run_split(lambda s, e: np.linalg.eigvals(Ad[s:e]), dmp.size, threads))
    modulus = np.hypot(a, omega)
    excess = a - tol * modulus
    unstable = (excess > 0).any(axis=1)
    top = excess.max(axis=1)
    # distance to coalescence of the undamped problem: the discriminant prod (l_i - l_j)^2 of the
    # eigenvalues l of M^-1 K (> 0: three distinct real ones, < 0: a coalesced pair) to the power
    # 1/12 (rad/s). It varies little with mu away from the window (a slope for the rare-event
    # method, where the smallest frequency gap first grows and then falls towards the window).
    l0, l1, l2 = lam_all[:, 0], lam_all[:, 1], lam_all[:, 2]
    disc = (((l0 - l1) * (l0 - l2) * (l1 - l2)) ** 2).real
    with np.errstate(invalid="ignore", over="ignore"):
        distance = np.abs(disc) ** (1.0 / 12.0)
    margin: np.ndarray = np.where(unstable, top, np.where(disc > 0, -distance, np.minimum(top, 0.0)))
    growth: np.ndarray = a.max(axis=1) + 0.0
    return growth, margin, np.asarray(unstable)


def _homogeneous_sums(v: dict[str, np.ndarray], nx: int) -> tuple[np.ndarray, np.ndarray]:
    """``S0h = nx k_h`` and ``S2h = k_h sum x_j^2`` of each sample's homogeneous pad (spec section 10)."""
    L, c = v["pad_length_m"], v["pad_offset_m"]
    k_h = v["young_modulus_pa"] * (L / nx) * v["pad_width_m"] / v["pad_thickness_m"]
    xi = (np.arange(nx) + 0.5) / nx - 0.5
    # sum (c + L xi)^2 = nx c^2 + 2 c L sum xi + L^2 sum xi^2
    sx2 = nx * c * c + 2 * c * L * xi.sum() + L * L * float(np.sum(xi * xi))
    return k_h * nx, k_h * sx2


# ---------------------------------------------------------------------------------------------
# methods


@dataclass(slots=True)
class UQResult:
    """The result of :func:`run_uq` (see :meth:`to_dict` for the JSON keys)."""

    method: str
    quantity: str
    threshold: float | None
    samples: int
    model_evaluations: int
    probability: float
    interval: tuple[float, float]
    seed: int
    inputs: tuple[str, ...]
    convergence: list[tuple[int, float, float, float]] = field(default_factory=list)
    sobol: dict[str, Any] | None = None
    subset: dict[str, Any] | None = None
    pce: dict[str, Any] | None = None
    X: np.ndarray | None = None
    Y: np.ndarray | None = None
    held_out: tuple[np.ndarray, np.ndarray] | None = None
    notes: list[str] = field(default_factory=list)
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping of the result.

        Keys: ``method``, ``quantity``, ``samples``, ``model_evaluations``,
        ``probability``, ``interval`` and the method's own keys (``sobol``: ``first`` and
        ``total``; ``subset``: ``cov`` and ``levels``; ``pce``: ``q2`` and
        ``surrogate_probability``).
        """
        out: dict[str, Any] = {
            "method": self.method,
            "quantity": self.quantity,
            "threshold": self.threshold,
            "samples": self.samples,
            "model_evaluations": self.model_evaluations,
            "probability": self.probability,
            "interval": list(self.interval),
            "seed": self.seed,
            "inputs": list(self.inputs),
            "convergence": [
                {"samples": n, "probability": p, "low": lo, "high": hi} for n, p, lo, hi in self.convergence
            ],
            "notes": list(self.notes),
        }
        if self.sobol is not None:
            out.update(self.sobol)
        if self.subset is not None:
            out.update(self.subset)
        if self.pce is not None:
            out.update(self.pce)
        out.update(self.extra)
        return out


def _uniforms(seed: int, key: int, n: int, d: int) -> np.ndarray:
    """``(n, d)`` uniforms on ``(0, 1)``, drawn in blocks of rows (the numbers of one ``(n, d)`` draw)."""
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(key,)))
    u = np.empty((n, d))
    for a in range(0, n, _DRAW_BLOCK):
        block = u[a : a + _DRAW_BLOCK]
        rng.random(out=block)
        # a quantile function is finite on (0, 1): 0 (probability 2**-53) is moved in
        block[block == 0.0] = 2.0**-54
    return u


def _checkpoints(n: int) -> list[int]:
    points = sorted({round(10 ** (e / 8)) for e in range(8, int(8 * math.log10(max(n, 10))) + 1)} | {n})
    return [c for c in points if 10 <= c <= n]


def _mc_convergence(event: np.ndarray) -> list[tuple[int, float, float, float]]:
    hits = np.cumsum(event)
    out = []
    for c in _checkpoints(event.size):
        lo, hi = wilson_interval(int(hits[c - 1]), c)
        out.append((c, float(hits[c - 1] / c), lo, hi))
    return out


def run_uq(
    spec: UQSpec | Mapping[str, Any],
    *,
    method: str = "mc",
    samples: int = 1000,
    seed: int = 0,
    threads: int = 2,
    workers: int = 1,
    bootstrap: int = 1000,
    progress: Callable[[int, int], None] | None = None,
    cancelled: Callable[[], bool] | None = None,
    keep_samples: bool = True,
) -> UQResult:
    """Run one uncertainty-propagation method (spec section 16).

    Parameters
    ----------
    spec
        The description.
    method
        ``mc`` (Monte-Carlo), ``qmc`` (scrambled Sobol' points, independent scramblings
        for the interval), ``sobol`` (Sobol' indices by Saltelli sampling, first order by
        the Saltelli 2010 estimator, total by Jansen's, bootstrap intervals; the random
        field is one input group), ``subset`` (subset simulation, OpenTURNS; ``samples``
        per level) or ``pce`` (a polynomial chaos of the quantity's continuous
        form, OpenTURNS, with its leave-one-out Q2; ``samples`` model runs, 80 % to fit and 20 % held out).
    samples
        Samples (base samples of ``sobol``, per level of ``subset``).
    seed
        Seed of the input draws and of the random fields (spec section 6).
    threads
        Threads of the model function (does not change a result).
    workers
        Processes that share the model runs of ``mc``, ``qmc`` and ``sobol`` (does not change a result).
    bootstrap
        Bootstrap resamples of the Sobol' intervals.
    progress, cancelled
        Called with ``(done, total)`` model runs; polled between batches (then
        :class:`~squeal_model.errors.CancelledError`).
    keep_samples
        Keep the inputs and quantities of the runs in the result (``X``, ``Y``).
    """
    if method not in METHODS:
        raise InvalidParameterError("method", f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or not 2 <= samples <= _MAX_SAMPLES:
        raise InvalidParameterError("samples", f"must be a whole number in [2, {_MAX_SAMPLES}], got {samples!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidParameterError("workers", f"must be a whole number >= 1, got {workers!r}")
    model = UQModel(spec, seed=seed, threads=threads)
    if not model.names:
        raise InvalidParameterError("inputs", "give at least one uncertain input")
    _ot()
    if method in ("subset", "pce") and model.random_field:
        raise InvalidParameterError(
            "method",
            f"{method} needs a deterministic model: a random field (sigma > 0) is not an input it can follow; "
            "use mc, qmc or sobol, or a homogeneous pad",
        )
    if method == "subset" and model.spec.quantity != "unstable" and not model.threshold > 0:
        raise InvalidParameterError(
            "threshold",
            f"subset simulation of {model.spec.quantity} needs a threshold > 0 (the event is 'unstable and above "
            "it'; stable samples follow the negative instability margin)",
        )
    runner = {"mc": _run_mc, "qmc": _run_qmc, "sobol": _run_sobol, "subset": _run_subset, "pce": _run_pce}[method]
    result = runner(model, int(samples), workers, bootstrap, progress, cancelled)
    if not keep_samples:
        result.X = result.Y = None
        result.held_out = None
    return result


def _evaluate(
    model: UQModel,
    X: np.ndarray,
    ids: np.ndarray,
    workers: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQOutput:
    """The model on ``X`` in this process or split between processes (the same numbers)."""
    model.check_draws(X)
    if workers == 1 or X.shape[0] < 2 * _CHUNK:
        return model.evaluate(X, ids, progress=progress, cancelled=cancelled)
    from concurrent.futures import ProcessPoolExecutor

    n = X.shape[0]
    edges = [*range(0, n, _CHUNK), n]
    parts: list[UQOutput] = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [
            pool.submit(_evaluate_part, model.spec, model.seed, model.threads, X[a:b], ids[a:b])
            for a, b in itertools.pairwise(edges)
        ]
        done = 0
        for fut, (a, b) in zip(futures, itertools.pairwise(edges), strict=True):
            if cancelled is not None and cancelled():
                for other in futures:
                    other.cancel()
                raise CancelledError(f"uncertainty propagation cancelled after {done} of {n} samples")
            parts.append(fut.result())
            done += b - a
            if progress is not None:
                progress(done, n)
    return _joined(parts)


def _evaluate_part(spec: UQSpec, seed: int, threads: int, X: np.ndarray, ids: np.ndarray) -> UQOutput:
    return UQModel(spec, seed=seed, threads=threads).evaluate(X, ids)


Runner = Callable[[UQModel, int, int, int, Callable[[int, int], None] | None, Callable[[], bool] | None], UQResult]


def _transient_keys(model: UQModel, out: UQOutput) -> dict[str, Any]:
    """For ``peak_disc_velocity``: the unstable samples whose transient had not saturated, counted apart."""
    if out.saturated is None:
        return {}
    unsaturated = int((out.unstable & ~out.saturated).sum())
    return {
        "extra": {
            "transient_max_ms": model.spec.transient_max_ms,
            "perturbation_m": model.spec.perturbation_m,
            "unsaturated_unstable_samples": unsaturated,
            "unstable_but_quiet_samples": int((out.unstable & (out.peak_disc_velocity <= model.threshold)).sum())
            if out.peak_disc_velocity is not None
            else 0,
        }
    }


def _base_result(model: UQModel, method: str, samples: int, evaluations: int) -> dict[str, Any]:
    return {
        "method": method,
        "quantity": model.spec.quantity,
        "threshold": None if model.spec.quantity == "unstable" else model.threshold,
        "samples": samples,
        "model_evaluations": evaluations,
        "seed": model.seed,
        "inputs": model.names,
    }


def _run_mc(
    model: UQModel,
    n: int,
    workers: int,
    _bootstrap: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQResult:
    U = _uniforms(model.seed, _INPUT_KEY, n, len(model.names))
    X = model.transform(U, out=U)  # in place: one (n, d) array
    del U
    out = _evaluate(model, X, np.arange(n), workers, progress, cancelled)
    event = model.event(out)
    hits = int(event.sum())
    return UQResult(
        **_base_result(model, "mc", n, n),
        **_transient_keys(model, out),
        probability=hits / n,
        interval=wilson_interval(hits, n),
        convergence=_mc_convergence(event),
        X=X,
        Y=model.quantity(out),
    )


def _run_qmc(
    model: UQModel,
    n: int,
    workers: int,
    _bootstrap: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQResult:
    from scipy.stats import qmc
    from scipy.stats import t as student

    d = len(model.names)
    # R independent scramblings of 2**m Sobol' points (8 <= R < 16): the interval from their spread
    m = max(0, math.floor(math.log2(max(n / 8, 1))))
    R = max(2, n // 2**m)
    ss = np.random.SeedSequence(model.seed, spawn_key=(_INPUT_KEY,))
    U = np.concatenate(
        [qmc.Sobol(d, scramble=True, seed=np.random.default_rng(s)).random_base2(m) for s in ss.spawn(R)]
    )
    U = np.where(U > 0.0, U, 2.0**-54)
    X = model.transform(U)
    total = R * 2**m
    out = _evaluate(model, X, np.arange(total), workers, progress, cancelled)
    event = model.event(out).astype(float).reshape(R, 2**m)
    means = event.mean(axis=1)
    p = float(means.mean())
    half = float(student.ppf(0.975, R - 1) * means.std(ddof=1) / math.sqrt(R)) if R > 1 else math.inf
    conv = []
    for r in range(2, R + 1):
        mr = means[:r]
        h = float(student.ppf(0.975, r - 1) * mr.std(ddof=1) / math.sqrt(r))
        conv.append((r * 2**m, float(mr.mean()), max(0.0, float(mr.mean()) - h), min(1.0, float(mr.mean()) + h)))
    return UQResult(
        **_base_result(model, "qmc", total, total),
        **_transient_keys(model, out),
        probability=p,
        interval=(max(0.0, p - half), min(1.0, p + half)),
        convergence=conv,
        X=X,
        Y=model.quantity(out),
        notes=[f"{R} independent scramblings of {2**m} scrambled Sobol' points; interval: Student t over them"],
    )


def _run_sobol(
    model: UQModel,
    n: int,
    workers: int,
    bootstrap: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQResult:
    try:
        from SALib.analyze.sobol import first_order, total_order
    except ImportError:  # pragma: no cover - depends on the installation
        raise UQUnavailableError("Sobol' indices need SALib: pip install 'squeal[uq]'") from None
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, int) or bootstrap < 10:
        raise InvalidParameterError("bootstrap", f"must be a whole number >= 10, got {bootstrap!r}")
    d = len(model.names)
    U = _uniforms(model.seed, _INPUT_KEY, n, 2 * d)
    A, B = model.transform(U[:, :d]), model.transform(U[:, d:])
    groups = list(model.names) + (["field"] if model.random_field else [])
    ids_a, ids_b = np.arange(n), np.arange(n, 2 * n)
    blocks_X = [A, B]
    blocks_ids = [ids_a, ids_b]
    for j in range(d):
        ABj = A.copy()
        ABj[:, j] = B[:, j]
        blocks_X.append(ABj)
        blocks_ids.append(ids_a)
    if model.random_field:
        blocks_X.append(A)
        blocks_ids.append(ids_b)
    X = np.concatenate(blocks_X)
    ids = np.concatenate(blocks_ids)
    out = _evaluate(model, X, ids, workers, progress, cancelled)
    Y = model.quantity(out).reshape(len(blocks_X), n)
    yA, yB, yAB = Y[0], Y[1], Y[2:]
    rng = np.random.default_rng(np.random.SeedSequence(model.seed, spawn_key=(_BOOTSTRAP_KEY,)))
    boot = rng.integers(0, n, size=(n, bootstrap))
    first: dict[str, dict[str, float]] = {}
    total: dict[str, dict[str, float]] = {}
    notes = []
    if np.ptp(np.concatenate([yA, yB])) <= np.finfo(float).eps:
        notes.append("the quantity is constant over the samples: every index is 0")
    constant = bool(np.ptp(np.concatenate([yA, yB])) <= np.finfo(float).eps)
    for g, name in enumerate(groups):
        if constant:  # SALib's estimators are 0 then (and warn)
            first[name] = {"value": 0.0, "low": 0.0, "high": 0.0}
            total[name] = {"value": 0.0, "low": 0.0, "high": 0.0}
            continue
        s1 = float(first_order(yA, yAB[g], yB))
        st = float(total_order(yA, yAB[g], yB))
        b1 = np.asarray(first_order(yA[boot], yAB[g][boot], yB[boot]), dtype=float)
        bt = np.asarray(total_order(yA[boot], yAB[g][boot], yB[boot]), dtype=float)
        lo1, hi1 = (float(x) for x in np.percentile(b1, [2.5, 97.5]))
        lot, hit = (float(x) for x in np.percentile(bt, [2.5, 97.5]))
        first[name] = {"value": s1, "low": lo1, "high": hi1}
        total[name] = {"value": st, "low": lot, "high": hit}
    event = model.event(out).reshape(len(blocks_X), n)[:2].ravel()  # A and B: 2n independent samples
    hits = int(event.sum())
    return UQResult(
        **_base_result(model, "sobol", n, X.shape[0]),
        **_transient_keys(model, out),
        probability=hits / (2 * n),
        interval=wilson_interval(hits, 2 * n),
        convergence=_mc_convergence(event),
        sobol={"first": first, "total": total, "bootstrap": bootstrap},
        X=X,
        Y=Y.ravel(),
        notes=[
            *notes,
            "first-order indices: Saltelli 2010 estimator; total: Jansen; 95 % percentile bootstrap intervals"
            + ("; the random field is one input group ('field')" if model.random_field else ""),
        ],
    )


class _Counted:
    """The model's performance function as OpenTURNS calls it, counting its runs."""

    def __init__(
        self,
        model: UQModel,
        cancelled: Callable[[], bool] | None,
        progress: Callable[[int, int], None] | None,
        budget: int,
    ) -> None:
        self.model, self.cancelled, self.progress, self.budget = model, cancelled, progress, budget
        self.calls = 0
        self.error: BaseException | None = None

    def __call__(self, X: Any) -> list[list[float]]:
        try:
            if self.cancelled is not None and self.cancelled():
                raise CancelledError(f"uncertainty propagation cancelled after {self.calls} model runs")
            arr = np.asarray(X, dtype=float)
            # a chain's candidate outside a parameter's valid range (a negative friction coefficient
            # of an unbounded normal, ...) is not a draw of the law: it is outside the event
            valid = self.model.valid_rows(arr)
            perf = np.full(arr.shape[0], -1e300)
            if valid.any():
                out = self.model.evaluate(arr[valid], np.zeros(int(valid.sum()), dtype=np.int64))
                perf[valid] = self.model.performance(out)
            self.calls += arr.shape[0]
            if self.progress is not None:
                self.progress(min(self.calls, self.budget), self.budget)
            return perf[:, None].tolist()  # type: ignore[no-any-return]
        except BaseException as exc:
            self.error = exc
            raise


#: Independent subset simulations of one ``subset`` run: its interval comes from their spread.
SUBSET_REPLICATES = 10


def _run_subset(
    model: UQModel,
    n: int,
    _workers: int,
    _bootstrap: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQResult:
    """Subset simulation: :data:`SUBSET_REPLICATES` independent runs of OpenTURNS' ``SubsetSampling``.

    OpenTURNS' own coefficient of variation of one run ignores most of the correlation of
    its Markov chains: on section 16's rare-event check (1.7e-5) ten runs of 5000 samples
    per level stated 0.18 and scattered by 0.45, their 95 % intervals covering the exact
    value 4 times in 10. The estimate here is the mean of independent runs and its
    interval the Student t interval of their spread (the ``cov`` reported is that of the
    mean); each run's own estimate and coefficient are in ``replicates``.
    """
    from scipy.stats import t as student

    ot = _ot()
    d = len(model.names)
    R = SUBSET_REPLICATES
    counted = _Counted(model, cancelled, progress, R * 6 * n)
    fn = ot.PythonFunction(d, 1, func_sample=counted)
    seeds = np.random.SeedSequence(model.seed, spawn_key=(_INPUT_KEY,)).generate_state(R)
    runs: list[dict[str, Any]] = []
    levels: list[dict[str, float]] = []
    with _OT_LOCK:
        for r, ot_seed in enumerate(seeds.tolist()):
            ot.RandomGenerator.SetSeed(int(ot_seed))
            vector = ot.CompositeRandomVector(fn, ot.RandomVector(model.distribution()))
            event = ot.ThresholdEvent(vector, ot.Greater(), model.performance_threshold())
            algo = ot.SubsetSampling(event)
            # n per level in blocks of at most 100 (with few blocks OpenTURNS' chains stay nearly
            # frozen: one block of n per level gave a 1-d check of 1.7e-5 at 0.03-0.9 times its value)
            block = math.gcd(n, 100)
            algo.setMaximumOuterSampling(n // block)
            algo.setBlockSize(block)
            algo.setConditionalProbability(0.1)
            try:
                algo.run()
            except Exception:
                if counted.error is not None:
                    raise counted.error from None
                raise
            res = algo.getResult()
            runs.append(
                {
                    "probability": float(res.getProbabilityEstimate()),
                    "cov": float(res.getCoefficientOfVariation()),
                    "levels": int(algo.getStepsNumber()),
                }
            )
            if r == 0:
                thresholds = [float(x) for x in algo.getThresholdPerStep()]
                probs = [float(x) for x in algo.getProbabilityEstimatePerStep()]
                levels = [{"threshold": t, "probability": q} for t, q in zip(thresholds, probs, strict=False)]
    ps = np.array([run["probability"] for run in runs])
    p = float(ps.mean())
    se = float(ps.std(ddof=1) / math.sqrt(R))
    half = float(student.ppf(0.975, R - 1)) * se
    return UQResult(
        **_base_result(model, "subset", n, counted.calls),
        probability=p,
        interval=(max(0.0, p - half), p + half),
        subset={
            "cov": se / p if p > 0 else math.inf,
            "levels": levels,
            "conditional_probability": 0.1,
            "replicates": runs,
        },
        notes=[
            f"subset simulation (OpenTURNS SubsetSampling, conditional probability 0.1, {n} samples per level) "
            f"of the instability margin, {R} independent runs: their mean, and the Student t interval of "
            "their spread; levels of the first run"
        ],
    )


def _run_pce(
    model: UQModel,
    n: int,
    _workers: int,
    _bootstrap: int,
    progress: Callable[[int, int], None] | None,
    cancelled: Callable[[], bool] | None,
) -> UQResult:
    ot = _ot()
    d = len(model.names)
    if n < 20:
        raise InvalidParameterError("samples", f"a surrogate needs at least 20 model runs, got {n}")
    X = model.transform(_uniforms(model.seed, _INPUT_KEY, n, d))
    out = model.evaluate(X, np.zeros(n, dtype=np.int64), progress=progress, cancelled=cancelled)
    y = model.surrogate_target(out)
    n_fit = max(10, round(0.8 * n))
    dist = model.distribution()
    with _OT_LOCK:
        ot.RandomGenerator.SetSeed(model.seed % 2**32)
        Xf, yf = ot.Sample(X[:n_fit]), ot.Sample(y[:n_fit, None])
        enumerate_fn = ot.LinearEnumerateFunction(d)
        basis = ot.OrthogonalProductPolynomialFactory(
            [ot.StandardDistributionPolynomialFactory(dist.getMarginal(j)) for j in range(d)], enumerate_fn
        )
        # the total degree of the best leave-one-out Q2 (full least-squares bases: exact, fast LOO)
        best: tuple[float, int, Any] | None = None
        for degree in range(1, _pce_degree(d, n_fit) + 1):
            size = enumerate_fn.getBasisSizeFromTotalDegree(degree)
            algo = ot.FunctionalChaosAlgorithm(Xf, yf, dist, ot.FixedStrategy(basis, size), ot.LeastSquaresStrategy())
            algo.run()
            fitted = algo.getResult()
            score = float(ot.FunctionalChaosValidation(fitted).computeR2Score()[0])
            if best is None or score > best[0]:
                best = (score, degree, fitted)
        assert best is not None
        q2, degree, result = best
        meta = result.getMetaModel()
        Xh = X[n_fit:]
        yh_model = y[n_fit:]
        yh_sur = np.asarray(meta(ot.Sample(Xh))).ravel() if Xh.shape[0] else np.empty(0)
    m = 100_000
    Xs = model.transform(_uniforms(model.seed, _SURROGATE_KEY, m, d))
    with _OT_LOCK:
        ys = np.asarray(meta(ot.Sample(Xs))).ravel()
    thr = _SURROGATE_UNSTABLE if model.spec.quantity == "unstable" else model.threshold
    hits_s = int((ys > thr).sum())
    event = model.event(out)
    hits = int(event.sum())
    held = (
        float(1 - np.mean((yh_sur - yh_model) ** 2) / np.var(yh_model))
        if yh_model.size > 1 and np.var(yh_model) > 0
        else math.nan
    )
    return UQResult(
        **_base_result(model, "pce", n, n),
        **_transient_keys(model, out),
        probability=hits / n,
        interval=wilson_interval(hits, n),
        convergence=_mc_convergence(event),
        pce={
            "q2": q2,
            "held_out_r2": held,
            "degree": degree,
            "training_samples": n_fit,
            "surrogate_probability": hits_s / m,
            "surrogate_interval": list(wilson_interval(hits_s, m)),
            "surrogate_samples": m,
            "target": "max_growth_rate" if model.spec.quantity == "unstable" else model.spec.quantity,
            "surrogate_threshold": thr,
        },
        X=X,
        Y=model.quantity(out),
        held_out=(yh_model, yh_sur),
        notes=[
            "probability and interval: the model runs themselves (Monte-Carlo); surrogate_probability: "
            f"the polynomial chaos of the largest growth rate (total degree {degree}, the best leave-one-out Q2 "
            f"of the degrees tried, least squares on {n_fit} runs) above {thr:g} on {m} points, "
            "its interval the sampling error of those points only (not the surrogate's error)"
        ],
    )


def _pce_degree(d: int, n_fit: int) -> int:
    """The largest total degree (at most 10) whose basis has at most half as many terms as fitting runs."""
    degree = 1
    for p in range(1, 11):
        if math.comb(d + p, p) <= n_fit // 2:
            degree = p
    return degree
