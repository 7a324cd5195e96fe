"""Model parameters (spec section 7) and presets.

:class:`ModelParams` is immutable and validated on construction. Vary it with
:meth:`ModelParams.replace` (or the ``with_...`` helpers); build it from a
preset name plus overrides with :func:`make_params`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._checks import real, whole
from .errors import InvalidParameterError

__all__ = ["MAX_SCALE_RATIO", "PRESETS", "SCALE", "ModelParams", "make_params", "preset_names"]

_POSITIVE = (
    "disc_mass_kg",
    "disc_stiffness_n_per_m",
    "pad_mass_kg",
    "pad_inertia_kg_m2",
    "support_spacing_m",
    "pad_length_m",
    "pad_width_m",
    "pad_thickness_m",
    "young_modulus_pa",
)
_NON_NEGATIVE = ("support_stiffness_1_n_per_m", "support_stiffness_2_n_per_m", "friction_arm_m")
_FINITE = ("support_displacement_m", "pad_offset_m")
# -- damping (spec section 10): viscous damping ratios, default 0 (the paper's undamped model) --
_DAMPING_RATIOS = ("disc_damping_ratio", "pad_damping_ratio", "tilt_damping_ratio")
# -- pad geometry (spec section 12): chamfers and a slot remove columns of springs, default none --
#: A column centre this close to a chamfer or slot boundary (in column widths) lies on it (spec section 12).
_ON_BOUNDARY = 1e-9
_GEOMETRY_LENGTHS = ("chamfer_leading_m", "chamfer_trailing_m", "slot_width_m")


_PAPER_PRINTED: dict[str, Any] = {
    "disc_mass_kg": 3.88,
    "disc_stiffness_n_per_m": 4.85e8,
    "pad_mass_kg": 0.07,
    "pad_inertia_kg_m2": 4.43e-6,
    "support_stiffness_1_n_per_m": 256e3,
    "support_stiffness_2_n_per_m": 256e3,
    "support_spacing_m": 0.020,
    "support_displacement_m": 0.5e-3,
    "pad_length_m": 0.030,
    "pad_width_m": 0.020,
    "pad_thickness_m": 0.010,
    "young_modulus_pa": 3000e6,
    "nx": 300,
    "nz": 200,
}

MAX_SCALE_RATIO = 1e6
"""How far a dimensional parameter may be from its :data:`SCALE` (a factor, either way)."""

SCALE: Mapping[str, float] = {
    **{name: value for name, value in _PAPER_PRINTED.items() if name not in ("nx", "nz")},
    "friction_arm_m": 0.020,
}
"""The scale of each dimensional parameter: the paper's printed rig (both presets' order of magnitude).

A positive parameter must lie within ``SCALE / MAX_SCALE_RATIO .. SCALE * MAX_SCALE_RATIO``; a
support stiffness, the friction arm and the support displacement may also be 0 (the
displacement's magnitude is bounded, its sign free). The pad offset is bounded by the pad length.
"""


@dataclass(frozen=True, slots=True, kw_only=True)
class ModelParams:
    """Parameters of the pin-on-disc model, SI units (spec section 7).

    Attributes
    ----------
    disc_mass_kg
        Modal mass of the disc ``M_d`` (kg).
    disc_stiffness_n_per_m
        Modal stiffness of the disc ``K_d`` (N/m).
    pad_mass_kg
        Mass of pad and housing ``M_p`` (kg).
    pad_inertia_kg_m2
        Rotary inertia ``J`` of the pad about ``G`` (kg m^2).
    support_stiffness_1_n_per_m, support_stiffness_2_n_per_m
        Thin-plate supports ``K_1`` (at ``x = c - d/2``) and ``K_2`` (at ``x = c + d/2``), N/m.
    support_spacing_m
        Spacing ``d`` of the supports (m).
    support_displacement_m
        Imposed displacement ``u`` of the supports' far ends towards the disc (m).
    pad_length_m, pad_width_m
        Friction surface ``L`` (along the sliding direction ``x``) and ``B`` (along ``z``), m.
    pad_thickness_m
        Height ``t`` of the contact springs (m).
    young_modulus_pa
        Mean Young modulus ``E0`` of the pad material (Pa).
    nx, nz
        Number of springs along ``x`` and ``z``.
    friction_arm_m
        Height ``h`` of ``G`` above the friction interface (m).
    pad_offset_m
        Position ``c`` of the pad centre relative to ``G`` along ``x`` (m).
    disc_damping_ratio, pad_damping_ratio, tilt_damping_ratio
        Viscous damping ratios ``zeta_d``, ``zeta_p``, ``zeta_phi`` of the disc, the pad's
        translation and its tilt (spec section 10), each in ``[0, 1)``; 0 (the default) is the
        paper's undamped model.
    chamfer_leading_m, chamfer_trailing_m
        Chamfer lengths at the leading (``-x``) and trailing (``+x``) edges (m, spec
        section 12): columns whose centre lies closer than this to the edge carry no spring.
    slot_width_m, slot_position_m
        Width of a slot across the pad and its centre's ``x`` relative to the pad centre (m):
        columns with ``|x_j - c - slot_position_m| < slot_width_m / 2`` carry no spring.
    """

    disc_mass_kg: float
    disc_stiffness_n_per_m: float
    pad_mass_kg: float
    pad_inertia_kg_m2: float
    support_stiffness_1_n_per_m: float
    support_stiffness_2_n_per_m: float
    support_spacing_m: float
    support_displacement_m: float
    pad_length_m: float
    pad_width_m: float
    pad_thickness_m: float
    young_modulus_pa: float
    nx: int
    nz: int
    friction_arm_m: float
    pad_offset_m: float
    # -- damping (spec section 10) --
    disc_damping_ratio: float = 0.0
    pad_damping_ratio: float = 0.0
    tilt_damping_ratio: float = 0.0
    # -- pad geometry (spec section 12) --
    chamfer_leading_m: float = 0.0
    chamfer_trailing_m: float = 0.0
    slot_width_m: float = 0.0
    slot_position_m: float = 0.0

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.name in ("nx", "nz"):
                value = whole(f.name, value, minimum=2, maximum=100_000, what="number of springs")
            else:
                value = real(
                    f.name,
                    value,
                    positive=f.name in _POSITIVE,
                    minimum=0.0 if f.name in (*_NON_NEGATIVE, *_GEOMETRY_LENGTHS) else None,
                    what="length" if f.name in _GEOMETRY_LENGTHS else "",
                )
                if f.name in _DAMPING_RATIOS and not 0.0 <= value < 1.0:
                    raise InvalidParameterError(f.name, f"must be a damping ratio in [0, 1), got {value:g}")
            object.__setattr__(self, f.name, value)
        self._check_scale()
        self._check_geometry_of_g()
        if not self.spring_columns.any():
            raise InvalidParameterError(
                "chamfer_leading_m" if self.chamfer_leading_m > 0 else "slot_width_m",
                f"chamfers {self.chamfer_leading_m:g} m + {self.chamfer_trailing_m:g} m and slot "
                f"{self.slot_width_m:g} m at {self.slot_position_m:g} m remove every column of the "
                f"{self.pad_length_m:g} m pad; at least one column must keep its springs",
            )
        if self.support_stiffness_1_n_per_m + self.support_stiffness_2_n_per_m <= 0.0:
            raise InvalidParameterError(
                "support_stiffness_1_n_per_m",
                "the two supports cannot both have zero stiffness (the pad would be free)",
            )

    def _check_scale(self) -> None:
        """Reject a dimensional value more than :data:`MAX_SCALE_RATIO` times off its :data:`SCALE`.

        Such values are no rig, and the numerics break down on them (``pad_inertia_kg_m2 = 1e-300``
        gave a 0 Hz mode, ``disc_mass_kg = 1e308`` overflowed).
        """
        for name, scale in SCALE.items():
            value = abs(getattr(self, name))
            if value == 0.0 and name not in _POSITIVE:
                continue  # a zero support stiffness, friction arm or displacement is a model
            ratio = value / scale
            if ratio > MAX_SCALE_RATIO or (name in _POSITIVE and ratio < 1.0 / MAX_SCALE_RATIO):
                low = "0" if name not in _POSITIVE else f"{scale / MAX_SCALE_RATIO:g}"
                times = f"{ratio:.3g}" if math.isfinite(ratio) else "over 1e308"
                raise InvalidParameterError(
                    name,
                    f"{getattr(self, name):g} is {times} times the scale {scale:g} of the paper's rig; the model "
                    f"takes values within a factor {MAX_SCALE_RATIO:g} of it ({low} .. {scale * MAX_SCALE_RATIO:g}"
                    f"{' in magnitude' if name in _FINITE else ''})",
                )

    def _check_geometry_of_g(self) -> None:
        """Reject a centre of mass ``G`` no pin-on-disc rig has (docs/model-notes.md, "Parameter limits")."""
        L = self.pad_length_m
        if abs(self.pad_offset_m) > L:
            raise InvalidParameterError(
                "pad_offset_m",
                f"{self.pad_offset_m:g} m puts the pad centre more than one pad length (L = {L:g} m) from its "
                f"centre of mass G; use |pad_offset_m| <= {L:g} m",
            )

    # -- derived quantities --------------------------------------------------------------
    @property
    def dx_m(self) -> float:
        """Column width ``dx = L / nx`` (m)."""
        return self.pad_length_m / self.nx

    @property
    def dz_m(self) -> float:
        """Row width ``dz = B / nz`` (m)."""
        return self.pad_width_m / self.nz

    @property
    def column_x_m(self) -> np.ndarray:
        """Column centres ``x_j`` relative to ``G``, shape ``(nx,)`` (m); ``j = 0`` is the leading edge."""
        c, length = self.pad_offset_m, self.pad_length_m
        return c - length / 2 + (np.arange(self.nx) + 0.5) * self.dx_m

    @property
    def support_arms_m(self) -> tuple[float, float]:
        """Distances ``(x_1, x_2) = (d/2 - c, d/2 + c)`` of the supports from ``G`` (m)."""
        half = self.support_spacing_m / 2
        return half - self.pad_offset_m, half + self.pad_offset_m

    @property
    def homogeneous_column_stiffness_n_per_m(self) -> float:
        """Column stiffness ``k_j = E0 dx B / t`` of a homogeneous pad (N/m)."""
        return self.young_modulus_pa * self.dx_m * self.pad_width_m / self.pad_thickness_m

    @property
    def spring_columns(self) -> np.ndarray:
        """``(nx,)`` whether each column carries springs (not removed by a chamfer or the slot, spec 12)."""
        # In units of the column width, where column centres are exact half-integers: a centre
        # within _ON_BOUNDARY of a chamfer or slot boundary is on it, and keeps its springs
        # (only a centre strictly within the removed length is cut), whatever the round-off.
        dx = self.dx_m
        s = np.arange(self.nx) + 0.5  # column centre from the leading edge (columns)
        removed = s < self.chamfer_leading_m / dx - _ON_BOUNDARY
        removed |= self.nx - s < self.chamfer_trailing_m / dx - _ON_BOUNDARY
        removed |= np.abs(s - self.nx / 2 - self.slot_position_m / dx) < self.slot_width_m / (2 * dx) - _ON_BOUNDARY
        return ~removed

    @property
    def has_removed_columns(self) -> bool:
        """Whether a chamfer or the slot removes any column (spec section 12)."""
        return bool(self.chamfer_leading_m or self.chamfer_trailing_m or self.slot_width_m) and not bool(
            self.spring_columns.all()
        )

    @property
    def damped(self) -> bool:
        """Whether any damping ratio is non-zero (spec section 10)."""
        return any(getattr(self, name) != 0.0 for name in _DAMPING_RATIOS)

    # -- variation -----------------------------------------------------------------------
    def replace(self, **changes: Any) -> ModelParams:
        """Return a copy with some parameters changed (validated again)."""
        unknown = set(changes) - set(self.names())
        if unknown:
            name = sorted(unknown)[0]
            raise InvalidParameterError(name, f"unknown parameter; known: {', '.join(self.names())}")
        return dataclasses.replace(self, **changes)

    def with_displacement(self, support_displacement_m: float) -> ModelParams:
        """Return a copy with another support displacement ``u`` (m)."""
        return self.replace(support_displacement_m=support_displacement_m)

    def with_grid(self, nx: int, nz: int) -> ModelParams:
        """Return a copy with another spring grid."""
        return self.replace(nx=nx, nz=nz)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Names of all parameters, in declaration order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    def to_dict(self) -> dict[str, float | int]:
        """Parameters as a JSON-ready mapping."""
        return {name: getattr(self, name) for name in self.names()}


# Calibrated by `squeal calibrate` against spec section 8 (see docs/calibration.md).
_CALIBRATED: dict[str, float] = {
    "disc_stiffness_n_per_m": 3.016e9,
    "pad_inertia_kg_m2": 1.500e-5,
    "friction_arm_m": 0.01946,
    "pad_offset_m": -0.003469,
}

# The paper's model has no damping (spec section 10: every ratio defaults to 0).
_UNDAMPED: dict[str, float] = dict.fromkeys(_DAMPING_RATIOS, 0.0)
# The paper's pad is a plain block (spec section 12: no chamfer, no slot).
_PLAIN_PAD: dict[str, float] = dict.fromkeys((*_GEOMETRY_LENGTHS, "slot_position_m"), 0.0)

PRESETS: Mapping[str, Mapping[str, Any]] = {
    "paper": {**_PAPER_PRINTED, **_CALIBRATED, **_UNDAMPED, **_PLAIN_PAD},
    "paper-as-printed": {
        **_PAPER_PRINTED,
        **_UNDAMPED,
        **_PLAIN_PAD,
        "friction_arm_m": _CALIBRATED["friction_arm_m"],
        "pad_offset_m": _CALIBRATED["pad_offset_m"],
    },
}


def preset_names() -> tuple[str, ...]:
    """Names of the built-in presets."""
    return tuple(PRESETS)


def make_params(preset: str = "paper", overrides: Mapping[str, Any] | None = None) -> ModelParams:
    """Build parameters from a preset and optional overrides.

    Parameters
    ----------
    preset
        A name of :data:`PRESETS` (``"paper"`` or ``"paper-as-printed"``).
    overrides
        Parameter names (spec section 7) mapped to values in SI units.

    Raises
    ------
    InvalidParameterError
        Unknown preset, unknown parameter name, or an invalid value.
    """
    if preset not in PRESETS:
        raise InvalidParameterError("preset", f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    values = dict(PRESETS[preset])
    for name, value in (overrides or {}).items():
        if name not in ModelParams.names():
            raise InvalidParameterError(name, f"unknown parameter; known: {', '.join(ModelParams.names())}")
        values[name] = value
    return ModelParams(**values)
