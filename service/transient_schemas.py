"""Request and response bodies of ``POST /v1/transients`` (the nonlinear transient, spec section 15)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, field_validator

from squeal_model.transient import DEFAULT_OUTPUT_RATE_HZ, DEFAULT_PERTURBATION_M, MAX_DURATION_S, MAX_MU

from .schemas import FiniteFloat, _ModelRequest

__all__ = ["MAX_RAMP_POINTS", "MAX_SERIES_POINTS", "TransientCreate", "TransientPublic"]

#: Most points of a ``mu`` or support-displacement ramp.
MAX_RAMP_POINTS = 1000
#: Most points of the compact series of an answer (``series_points``).
MAX_SERIES_POINTS = 20_000

RampPoint = Annotated[
    list[FiniteFloat], Field(min_length=2, max_length=2, description="[t_ms, value]: a time (ms) and the value then")
]


class TransientCreate(_ModelRequest):
    """A nonlinear transient from the perturbed static equilibrium (``squeal transient --json``).

    The ``tolerance`` is that of the modes (their growth rate at ``t = 0`` and the dominant
    branch); ``field`` as in ``/v1/analyses``.
    """

    model_config = ConfigDict(
        json_schema_extra={
            "examples": [
                {"mu": 0.3, "duration_ms": 25},
                {"mu": 0.25, "duration_ms": 5, "mu_ramp": [[5, 0.3]], "series_points": 1000},
                {"mu": 0.3, "duration_ms": 25, "field": {"sigma_mpa": 300, "patch_mm": 2, "seed": 1}},
            ]
        }
    )

    mu: float = Field(
        ge=0, le=MAX_MU, allow_inf_nan=False, description=f"friction coefficient at t = 0 (0..{MAX_MU:g})"
    )
    duration_ms: float = Field(gt=0, le=MAX_DURATION_S * 1e3, allow_inf_nan=False, description="length of the run (ms)")
    perturbation_m: float = Field(
        default=DEFAULT_PERTURBATION_M,
        ge=-1e-3,
        le=1e-3,
        allow_inf_nan=False,
        description="disc displacement added to the static equilibrium at t = 0 (m)",
    )
    output_rate_hz: float = Field(
        default=DEFAULT_OUTPUT_RATE_HZ,
        gt=0,
        le=1e8,
        allow_inf_nan=False,
        description="rate of the computed output series (Hz); duration x rate is capped (SQUEAL_MAX_TRANSIENT_SAMPLES)",
    )
    mu_ramp: list[RampPoint] | None = Field(
        default=None,
        max_length=MAX_RAMP_POINTS,
        description="piecewise-linear mu(t) after t = 0: [[t_ms, mu], ...], times increasing; constant after the last",
    )
    support_displacement_ramp: list[RampPoint] | None = Field(
        default=None,
        max_length=MAX_RAMP_POINTS,
        description="piecewise-linear support displacement u(t) after t = 0: [[t_ms, u_m], ...] (u in m)",
    )
    stop_at_first_peak: bool = Field(default=False, description="end the run at its first peak")
    name_branch: bool = Field(
        default=True,
        description="name the branch of the dominant frequency (a friction sweep 0..mu by 0.005, counted against "
        "SQUEAL_MAX_SWEEP_COST)",
    )
    series_points: int = Field(
        default=2000,
        ge=16,
        le=MAX_SERIES_POINTS,
        description="most points of the answer's series and envelope (the output series decimated; see `series`)",
    )

    @field_validator("mu_ramp", "support_displacement_ramp")
    @classmethod
    def _times_increase(cls, ramp: list[list[float]] | None) -> list[list[float]] | None:
        previous = 0.0
        for i, (t_ms, _) in enumerate(ramp or ()):
            if t_ms < 0:
                raise ValueError(f"point {i}: the time {t_ms:g} ms is negative")
            if t_ms <= previous and not (i == 0 and t_ms == 0):
                raise ValueError(
                    f"times must increase strictly after t = 0: point {i} at {t_ms:g} ms follows {previous:g} ms"
                )
            previous = t_ms
        return ramp


class TransientSeriesPublic(BaseModel):
    """The output series decimated to at most ``series_points`` samples.

    Every value is the output series' own at that sample (nothing averaged). When the series is
    longer than ``series_points``, it is cut into ``series_points / 2`` consecutive blocks and of
    each the two samples where the disc displacement is smallest and largest are kept, in time
    order: the envelope of the oscillation survives the decimation (a stride would alias it).
    """

    computed_samples: int = Field(description="samples of the computed output series (duration x rate + 1)")
    t_s: list[float]
    disc_displacement_m: list[float]
    disc_velocity_m_per_s: list[float]
    pad_displacement_m: list[float]
    pad_tilt_rad: list[float]
    normal_force_n: list[float]
    contact_columns: list[int]
    contact_length_m: list[float]


class TransientEnvelopePublic(BaseModel):
    """The envelope ``|y_d - y_d,eq|`` at the extrema of the disc displacement (located exactly).

    At most ``series_points`` points: with more extrema, the largest of each of ``series_points``
    consecutive blocks.
    """

    extrema: int = Field(description="extrema of the disc displacement in the run")
    t_s: list[float]
    envelope_m: list[float]


class TransientSummaryPublic(BaseModel):
    """The ``squeal transient --json`` object (spec section 15)."""

    growth_rate_fit_per_s: float | None
    linear_growth_rate_fit_per_s: float | None
    first_kink_time_s: float | None
    cea_growth_rate_per_s: float
    first_peak_disc_displacement_m: float
    first_peak_time_s: float
    peak_disc_velocity_m_per_s: float
    rms_disc_velocity_m_per_s: float
    min_contact_columns: int
    equilibrium_contact_columns: int
    separated: bool
    dominant_frequency_hz: float | None
    dominant_branch: str | None
    duration_s: float
    stopped_at_first_peak: bool
    mu: float
    perturbation_m: float
    equilibrium_disc_displacement_m: float


class TransientPublic(BaseModel):
    """A transient: its summary, the compact series and the envelope."""

    summary: TransientSummaryPublic
    series: TransientSeriesPublic
    envelope: TransientEnvelopePublic
    field_tolerance: float | None = Field(default=None, description="a correlated field's tolerance (when not 0)")
    covariance_error_bound: float | None = Field(default=None, description="its bound reached (when not 0)")
