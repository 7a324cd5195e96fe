"""API schemas: the request and response bodies of the HTTP interface."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from squeal_model import preset_names

__all__ = [
    "AnalysisCreate",
    "AnalysisPublic",
    "BranchPublic",
    "ErrorPublic",
    "GridSpec",
    "HealthPublic",
    "ModePublic",
    "PartialPointPublic",
    "PointPublic",
    "Progress",
    "RandomField",
    "SensitivityCreate",
    "SensitivityPublic",
    "StudiesPublic",
    "StudyCreate",
    "StudyPublic",
    "StudyResultPublic",
    "SweepCreate",
    "SweepPublic",
    "TransientPointPublic",
]

StudyStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
NonNegFloat = Annotated[float, Field(ge=0, allow_inf_nan=False)]
PosFloat = Annotated[float, Field(gt=0, allow_inf_nan=False)]
Mu = Annotated[float, Field(ge=0, le=10, allow_inf_nan=False, description="friction coefficient (0..10)")]
SigmaMpa = Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False, description="standard deviation (MPa)")]


_MIN_PATCH_MM = 1e-300


def _patch_in_metres(value: float) -> float:
    if value < _MIN_PATCH_MM:  # the schema's minimum; below it a patch edge may be 0 m in SI units
        raise ValueError(
            f"a patch edge of {value!r} mm is below {_MIN_PATCH_MM:g} mm (it may be 0 m in SI units); "
            f"give at least {_MIN_PATCH_MM:g} mm"
        )
    return value


PatchMm = Annotated[
    float,
    Field(
        gt=0, le=1e4, allow_inf_nan=False, description="patch edge (mm)", json_schema_extra={"minimum": _MIN_PATCH_MM}
    ),
    AfterValidator(_patch_in_metres),
]
CorrelationMm = Annotated[
    float, Field(ge=1e-6, le=1e6, allow_inf_nan=False, description="correlation length l (mm, spec section 11)")
]
FieldTolerance = Annotated[
    float,
    Field(
        ge=0,
        lt=1,
        allow_inf_nan=False,
        description="error allowed on every covariance entry of a correlated field, 0 <= t < 1 (0: exact; "
        "spec section 11); the results name it and the bound reached",
    ),
]
Kernel = Literal["exponential", "squared-exponential"]
Marginal = Literal["truncnormal", "lognormal"]
_PRESET = Field(
    default="paper",
    max_length=64,
    description="parameter preset",
    json_schema_extra={"enum": list(preset_names())},  # the core names an unknown preset in its 422
)
_MAX_PARAM_INT = 2**63 - 1
# A JSON integer is bounded like a float (a 401-digit one overflowed float() in the core: a 500).
ParamValue = Annotated[float, Field(allow_inf_nan=False)] | Annotated[int, Field(ge=-_MAX_PARAM_INT, le=_MAX_PARAM_INT)]

_PARAMS_DOC = 'overrides of the preset, spec section 7 names in SI units (e.g. {"nx": 100})'


class _Strict(BaseModel):
    # strict: no coercion of request values ("1024" is not an integer, true is not a number); a JSON
    # integer is still accepted where a float is expected.
    model_config = ConfigDict(extra="forbid", strict=True)


def _unique_sorted(values: list[float] | None) -> list[float] | None:
    if values is not None and len(set(values)) != len(values):
        raise ValueError("values must be distinct")
    return values


class GridSpec(_Strict):
    """The study grid: every combination of the three lists is one grid point.

    The third list is ``patch_mm`` (the paper's patch fields) or, with a ``kernel``,
    ``correlation_mm`` (correlated fields, spec section 11).
    """

    mu: list[Mu] = Field(min_length=1, max_length=10_000, description="friction coefficients")
    sigma_mpa: list[SigmaMpa] = Field(
        min_length=1, max_length=10_000, description="standard deviations of the patch modulus (MPa)"
    )
    patch_mm: list[PatchMm] | None = Field(
        default=None, min_length=1, max_length=10_000, description="patch edges (mm); or give correlation_mm"
    )
    # -- correlated fields (spec section 11) --
    correlation_mm: list[CorrelationMm] | None = Field(
        default=None, min_length=1, max_length=10_000, description="correlation lengths (mm), with a kernel"
    )
    kernel: Kernel | None = Field(default=None, description="kernel of a correlated field (with correlation_mm)")
    marginal: Marginal = Field(default="truncnormal", description="law of the modulus (lognormal: correlated only)")
    field_tolerance: FieldTolerance = 0.0

    _distinct = field_validator("mu", "sigma_mpa", "patch_mm", "correlation_mm")(_unique_sorted)

    @model_validator(mode="after")
    def _one_field_kind(self) -> GridSpec:
        if (self.patch_mm is None) == (self.correlation_mm is None):
            raise ValueError("give patch_mm (patch fields) or correlation_mm with a kernel (correlated fields)")
        if self.correlation_mm is not None and self.kernel is None:
            raise ValueError("correlation_mm needs a kernel (exponential or squared-exponential)")
        if self.patch_mm is not None and (self.kernel is not None or self.marginal != "truncnormal"):
            raise ValueError("patch fields take no kernel and only the truncnormal marginal")
        if self.patch_mm is not None and self.field_tolerance != 0:
            raise ValueError("field_tolerance applies to correlated fields only (patch fields are exact)")
        return self

    def sizes(self) -> list[float]:
        """The third coordinate of the grid: patch edges or correlation lengths (mm)."""
        sizes = self.patch_mm if self.patch_mm is not None else self.correlation_mm
        assert sizes is not None
        return sizes

    def stored(self) -> dict[str, Any]:
        """The grid as stored with a study (only the keys of its field kind)."""
        exclude = {"marginal"} if self.patch_mm is not None else set()
        if self.field_tolerance == 0:  # exact: stored as before the option existed
            exclude.add("field_tolerance")
        return self.model_dump(exclude_none=True, exclude=exclude)


class StudyCreate(_Strict):
    """A Monte-Carlo study over a grid; every point uses the same ``seed``."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {
                    "preset": "paper",
                    "params": {},
                    "grid": {"mu": [0.25, 0.3], "sigma_mpa": [100, 300], "patch_mm": [2]},
                    "samples": 64,
                    "seed": 42,
                },
                {
                    "grid": {"mu": [0.3], "sigma_mpa": [500], "correlation_mm": [1], "kernel": "exponential"},
                    "samples": 16,
                    "seed": 7,
                },
                {
                    "grid": {"mu": [0.3], "sigma_mpa": [300], "patch_mm": [2]},
                    "samples": 16,
                    "seed": 1,
                    "transient_max_ms": 50,
                    "audible_velocity_m_per_s": 0.001,
                },
            ]
        }
    )

    preset: str = _PRESET
    params: dict[str, ParamValue] = Field(default_factory=dict, max_length=64, description=_PARAMS_DOC)
    grid: GridSpec
    samples: int = Field(ge=1, description="random fields per grid point")
    seed: int = Field(ge=0, le=2**63 - 1, description="seed of every point's SeedSequence")
    tolerance: PosFloat = Field(default=1e-6, le=1.0, description="instability tolerance (spec section 4)")
    # -- transient studies (spec section 15), as squeal study --transient-max-ms / --audible-velocity-m-per-s --
    transient_max_ms: float | None = Field(
        default=None,
        gt=0,
        le=10_000,
        allow_inf_nan=False,
        description="also run each sample's nonlinear transient until its first peak or this long (ms); "
        "its cost counts against SQUEAL_MAX_STUDY_COST",
    )
    audible_velocity_m_per_s: NonNegFloat | None = Field(
        default=None,
        description="with transient_max_ms: a sample is audible when its peak disc velocity exceeds this (m/s, "
        "default 1e-3)",
    )

    @model_validator(mode="after")
    def _audible_needs_transient(self) -> StudyCreate:
        if self.audible_velocity_m_per_s is not None and self.transient_max_ms is None:
            raise ValueError("audible_velocity_m_per_s needs transient_max_ms (a transient study)")
        return self


class Progress(BaseModel):
    """Samples done of the total."""

    done: int
    total: int


class PartialPointPublic(BaseModel):
    """A grid point begun and not finished: how many of its samples are stored."""

    index: int = Field(description="position of the point in the grid (mu slowest, size fastest)")
    mu: float
    sigma_mpa: float
    patch_mm: float | None = Field(description="patch edge (mm); null for a correlated field")
    correlation_mm: float | None = Field(description="correlation length (mm); null for patches")
    samples: Progress = Field(description="samples stored of the point's samples")


class StudyPublic(BaseModel):
    """A study and its state."""

    id: str
    status: StudyStatus
    preset: str
    params: dict[str, Any]
    grid: GridSpec
    samples: int
    seed: int
    tolerance: float
    progress: Progress
    points: Progress = Field(description="grid points done of the total")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    error: str | None = Field(description="why the study failed (null otherwise)")
    transient_max_ms: float | None = Field(
        default=None, description="a transient study's maximum duration of each sample's run (ms); null: modal"
    )
    audible_velocity_m_per_s: float | None = Field(
        default=None, description="a transient study's audible threshold (m/s); null for a modal study"
    )
    partial_points: list[PartialPointPublic] = Field(
        default_factory=list,
        description="grid points begun and not finished, with the samples stored of each: while it runs, the "
        "points in progress; once cancelled or failed, how far the running ones got (their samples are not "
        "in the result, which has finished points only); empty once succeeded",
    )


class StudiesPublic(BaseModel):
    """A page of studies, newest first."""

    data: list[StudyPublic]
    next_cursor: str | None = Field(description="pass as `cursor` for the next page; null on the last page")


class FrequencyStatsPublic(BaseModel):
    """Frequency statistics of one mode (Hz)."""

    min: float
    max: float
    mean: float
    p05: float
    p50: float
    p95: float


class ModeStatsPublic(BaseModel):
    """Statistics of one mode over the samples."""

    frequency_hz: FrequencyStatsPublic


class TransientPointPublic(BaseModel):
    """A transient study point's ``transient`` object (``squeal study --transient-max-ms --json``, spec 15)."""

    max_duration_s: float
    audible_velocity_m_per_s: float
    perturbation_m: float
    audible: int = Field(description="samples whose peak disc velocity exceeds the threshold")
    audible_fraction: float
    audible_ci95: list[float] = Field(description="Wilson 95 % interval of the audible fraction")
    unstable_quiet: int = Field(description="samples the modes call unstable that saturate below the threshold")
    unstable_unsaturated: int = Field(description="unstable samples that had not saturated by max_duration_s")
    stable_audible: int
    saturated: int = Field(description="samples that reached their first peak within max_duration_s")
    peak_velocity_m_per_s: dict[str, float] | None = Field(
        description="min, percentiles and max of the saturated samples' peak disc velocity (m/s); null if none"
    )
    unstable_peak_velocity_m_per_s: dict[str, float] | None = Field(description="the same of the unstable ones")
    unstable_first_peak_m: dict[str, float] | None = Field(description="their first peaks (m)")


class PointPublic(BaseModel):
    """One grid point: its coordinates and the ``squeal study --json`` fields."""

    mu: float
    sigma_mpa: float
    patch_mm: float | None = Field(description="patch edge (mm); null for a correlated field")
    samples: int
    unstable: int
    unstable_fraction: float
    ci95: list[float]
    modes: list[ModeStatsPublic]
    # -- correlated fields (spec section 11) --
    correlation_mm: float | None = Field(default=None, description="correlation length (mm); null for patches")
    kernel: str | None = Field(default=None, description="kernel of a correlated field; null for patches")
    marginal: str = Field(default="truncnormal", description="law of the modulus")
    field_tolerance: float | None = Field(default=None, description="the grid's field_tolerance (absent when exact)")
    covariance_error_bound: float | None = Field(
        default=None, description="bound on the error of any covariance entry reached with it (absent when exact)"
    )
    transient: TransientPointPublic | None = Field(
        default=None, description="a transient study's audible fraction and saturation counts (absent when modal)"
    )

    # no return annotation: pydantic would take it for the schema of the answer instead of the fields'
    @model_serializer(mode="wrap")
    def _exact_without_tolerance(self, handler: SerializerFunctionWrapHandler):  # type: ignore[no-untyped-def]
        # the squeal study --json object: the tolerance keys only when the point used one
        data: dict[str, Any] = handler(self)
        if self.field_tolerance is None:
            data.pop("field_tolerance", None)
            data.pop("covariance_error_bound", None)
        if self.transient is None:
            data.pop("transient", None)
        return data


class StudyResultPublic(BaseModel):
    """The result of a finished study, points in grid order (mu slowest, patch fastest)."""

    points: list[PointPublic]
    partial_points: list[PartialPointPublic] = Field(
        default_factory=list,
        description="a cancelled or failed study's points begun and not finished (samples stored of each)",
    )


class RandomField(_Strict):
    """A random field as in ``squeal analyse --sigma-mpa S (--patch-mm P | --kernel K --correlation-mm L) --seed N``."""

    model_config = ConfigDict(json_schema_extra={"examples": [{"sigma_mpa": 300, "patch_mm": 2, "seed": 1}]})

    sigma_mpa: SigmaMpa
    patch_mm: PatchMm | None = Field(default=None, description="patch edge (mm); or give kernel and correlation_mm")
    seed: int = Field(default=0, ge=0, le=2**63 - 1)
    # -- correlated fields (spec section 11): sample 0 of the study with this seed --
    kernel: Kernel | None = None
    correlation_mm: CorrelationMm | None = None
    marginal: Marginal = "truncnormal"
    field_tolerance: FieldTolerance = 0.0

    @model_validator(mode="after")
    def _one_field_kind(self) -> RandomField:
        if (self.patch_mm is None) == (self.correlation_mm is None) or (self.correlation_mm is None) != (
            self.kernel is None
        ):
            raise ValueError("give patch_mm, or kernel and correlation_mm (a correlated field)")
        if self.patch_mm is not None and self.marginal != "truncnormal":
            raise ValueError("patch fields have only the truncnormal marginal")
        if self.patch_mm is not None and self.field_tolerance != 0:
            raise ValueError("field_tolerance applies to correlated fields only (patch fields are exact)")
        return self


class _ModelRequest(_Strict):
    preset: str = _PRESET
    params: dict[str, ParamValue] = Field(default_factory=dict, max_length=64, description=_PARAMS_DOC)
    tolerance: PosFloat = Field(default=1e-6, le=1.0)
    field: RandomField | None = Field(default=None, description="random field; homogeneous E0 when null")


class AnalysisCreate(_ModelRequest):
    """One analysis (``squeal analyse --json``)."""

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [{"mu": 0.3}, {"mu": 0.3, "field": {"sigma_mpa": 300, "patch_mm": 2, "seed": 1}}]
        }
    )

    mu: Mu = 0.3


class ParticipationPublic(BaseModel):
    """Modal participation of the three degrees of freedom."""

    disc: float
    pad_translation: float
    pad_tilt: float


class ModePublic(BaseModel):
    """One complex mode."""

    frequency_hz: float
    growth_rate_per_s: float
    damping_ratio: float
    unstable: bool
    participation: ParticipationPublic


class AnalysisPublic(BaseModel):
    """The ``squeal analyse --json`` object."""

    mu: float
    unstable: bool
    normal_force_n: float
    contact_length_m: float
    max_pressure_pa: float
    modes: list[ModePublic]


class SweepCreate(_ModelRequest):
    """A friction sweep (``squeal sweep --json``): ``mu_start, mu_start + mu_step, ..., mu_stop``."""

    model_config = ConfigDict(json_schema_extra={"examples": [{"mu_start": 0.1, "mu_stop": 0.5, "mu_step": 0.05}]})

    mu_start: Mu
    mu_stop: Mu
    mu_step: Annotated[float, Field(ge=1e-6, le=10, allow_inf_nan=False, description="step of mu (>= 1e-6)")]
    precision: float = Field(
        default=1e-4, ge=1e-9, le=1.0, allow_inf_nan=False, description="bisection precision of the critical mu"
    )


class LockInPublic(BaseModel):
    """A friction window with mode lock-in."""

    mu_start: float
    mu_end: float
    modes: list[str]
    open_start: bool
    open_end: bool


class BranchPublic(BaseModel):
    """A tracked mode branch of a sweep (spec section 14): its name and its mode at every point."""

    name: str
    mode_index: list[int] = Field(description="index of the branch's mode (frequency order) at each point")


class SweepPublic(BaseModel):
    """The ``squeal sweep --json`` object."""

    points: list[AnalysisPublic]
    branches: list[BranchPublic]
    lock_in: list[LockInPublic]


# -- sensitivity (spec section 13) --
ModeName = Literal["disc", "pad_translation", "pad_tilt"]


class SensitivityCreate(_ModelRequest):
    """The sensitivity of the lock-in pair to the column moduli (``squeal sensitivity --json``)."""

    model_config = ConfigDict(json_schema_extra={"examples": [{"mu": 0.2, "pair": ["pad_translation", "pad_tilt"]}]})

    mu: Mu
    pair: list[ModeName] | None = Field(
        default=None,
        min_length=2,
        max_length=2,
        description="the pair's two modes; default: the pair that coalesces in the homogeneous sweep",
    )


class SensitivityPublic(BaseModel):
    """The ``squeal sensitivity --json`` object."""

    mu: float
    quantity: Literal["growth_rate", "frequency_gap"]
    pair: list[str]
    value: float = Field(description="growth rate (1/s) when locked in, else frequency gap f_upper - f_lower (Hz)")
    column_sensitivity_per_pa: list[float] = Field(description="dQ/dE_j per column (per Pa), zero where inactive")
    active: list[bool]


class ErrorPublic(BaseModel):
    """An error: ``detail`` says what is wrong and what to do."""

    detail: str


class HealthPublic(BaseModel):
    """Liveness or readiness."""

    status: Literal["ok", "unavailable"]
    checks: dict[str, str] = Field(default_factory=dict)
