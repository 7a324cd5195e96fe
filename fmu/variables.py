"""The variables of the squeal FMUs: one table shared by both FMI versions and the docs.

Each :class:`VariableSpec` names a variable, its causality, type, unit and a description
that states the unit. The slaves register exactly these (plus, for FMI 3.0, the array
variables of :data:`FMI3_ARRAYS`); ``docs/fmu.md`` shows the same table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = [
    "FMI3_ARRAYS",
    "INPUTS",
    "MODEL_PARAMETERS",
    "OUTPUTS",
    "PARAMETERS",
    "VARIABLES",
    "VariableSpec",
    "markdown_table",
]

Causality = Literal["parameter", "structuralParameter", "input", "output"]
Kind = Literal["Real", "Integer", "Boolean", "String"]


@dataclass(frozen=True, slots=True)
class VariableSpec:
    """One FMU variable.

    Attributes
    ----------
    name
        Variable name (model parameters keep their names of spec section 7).
    causality
        FMI causality.
    kind
        FMI 2.0 type (``Real`` is ``Float64`` in FMI 3.0, ``Integer`` ``Int32``, or
        ``UInt64`` for the structural parameters ``nx``/``nz``).
    unit
        SI unit, ``""`` when dimensionless.
    description
        What the variable is, with its unit.
    """

    name: str
    causality: Causality
    kind: Kind
    unit: str
    description: str


#: Descriptions and units of the model parameters (spec section 7), in declaration order.
MODEL_PARAMETERS: tuple[VariableSpec, ...] = tuple(
    VariableSpec(name, "parameter", kind, unit, description)  # type: ignore[arg-type]
    for name, kind, unit, description in (
        ("disc_mass_kg", "Real", "kg", "modal mass of the disc M_d (kg)"),
        ("disc_stiffness_n_per_m", "Real", "N/m", "modal stiffness of the disc K_d (N/m)"),
        ("pad_mass_kg", "Real", "kg", "mass of pad and housing M_p (kg)"),
        ("pad_inertia_kg_m2", "Real", "kg.m2", "rotary inertia J of the pad about G (kg m^2)"),
        ("support_stiffness_1_n_per_m", "Real", "N/m", "support stiffness K_1 at x = c - d/2 (N/m)"),
        ("support_stiffness_2_n_per_m", "Real", "N/m", "support stiffness K_2 at x = c + d/2 (N/m)"),
        ("support_spacing_m", "Real", "m", "spacing d of the two supports (m)"),
        ("pad_length_m", "Real", "m", "length L of the friction surface along the sliding direction (m)"),
        ("pad_width_m", "Real", "m", "width B of the friction surface (m)"),
        ("pad_thickness_m", "Real", "m", "height t of the contact springs (m)"),
        ("young_modulus_pa", "Real", "Pa", "mean Young modulus E0 of the pad material (Pa)"),
        ("nx", "Integer", "", "number of contact springs along x (sliding direction), dimensionless"),
        ("nz", "Integer", "", "number of contact springs along z (across the pad), dimensionless"),
        ("friction_arm_m", "Real", "m", "height h of the pad reference point G above the friction interface (m)"),
        ("pad_offset_m", "Real", "m", "position c of the pad centre relative to G along x (m)"),
        # -- damping (spec section 10) --
        ("disc_damping_ratio", "Real", "", "viscous damping ratio zeta_d of the disc, in [0, 1) (dimensionless)"),
        ("pad_damping_ratio", "Real", "", "viscous damping ratio zeta_p of pad translation, in [0, 1) (dimensionless)"),
        ("tilt_damping_ratio", "Real", "", "viscous damping ratio zeta_phi of the pad tilt, in [0, 1) (dimensionless)"),
    )
)

#: Parameters of the FMU beyond the model parameters.
PARAMETERS: tuple[VariableSpec, ...] = (
    VariableSpec(
        "preset",
        "parameter",
        "String",
        "",
        "parameter preset the model parameters start from ('paper' or 'paper-as-printed'); "
        "a model parameter that the importer sets overrides it",
    ),
    *MODEL_PARAMETERS,
    VariableSpec(
        "field_file",
        "parameter",
        "String",
        "",
        "path of a .npy or CSV file of the (nz, nx) cell Young moduli (Pa); empty for none",
    ),
    VariableSpec(
        "field_sigma_pa",
        "parameter",
        "Real",
        "Pa",
        "standard deviation of a generated random patch field of the Young modulus (Pa); 0 for none",
    ),
    VariableSpec("field_patch_m", "parameter", "Real", "m", "patch edge of the generated random field (m)"),
    VariableSpec(
        "field_seed",
        "parameter",
        "Integer",
        "",
        "seed of the generated random field (>= 0), as in squeal analyse --seed",
    ),
    VariableSpec(
        "instability_tolerance",
        "parameter",
        "Real",
        "",
        "a mode is unstable when its growth rate exceeds this factor times |s| (dimensionless)",
    ),
    VariableSpec(
        "initial_disc_displacement_m",
        "parameter",
        "Real",
        "m",
        "disc displacement about the static equilibrium at the start of the time response (m)",
    ),
)

INPUTS: tuple[VariableSpec, ...] = (
    VariableSpec("mu", "input", "Real", "", "friction coefficient, >= 0 (dimensionless)"),
    VariableSpec(
        "support_displacement_m",
        "input",
        "Real",
        "m",
        "imposed displacement u of the supports' far ends towards the disc (m)",
    ),
)

_MODE_OUTPUTS = tuple(
    spec
    for k in (1, 2, 3)
    for spec in (
        VariableSpec(
            f"mode{k}_frequency_hz", "output", "Real", "Hz", f"frequency of mode {k}, modes sorted by frequency (Hz)"
        ),
        VariableSpec(
            f"mode{k}_growth_rate_per_s",
            "output",
            "Real",
            "1/s",
            f"growth rate (real part of s) of mode {k}; positive grows (1/s)",
        ),
        VariableSpec(
            f"mode{k}_damping_ratio", "output", "Real", "", f"damping ratio -a/|s| of mode {k} (dimensionless)"
        ),
    )
)

OUTPUTS: tuple[VariableSpec, ...] = (
    *_MODE_OUTPUTS,
    VariableSpec("unstable", "output", "Boolean", "", "true while a mode is unstable (mode lock-in)"),
    VariableSpec("max_growth_rate_per_s", "output", "Real", "1/s", "largest growth rate of the three modes (1/s)"),
    VariableSpec(
        "unstable_frequency_hz",
        "output",
        "Real",
        "Hz",
        "frequency of the fastest-growing unstable mode, 0 when stable (Hz)",
    ),
    VariableSpec("normal_force_n", "output", "Real", "N", "total normal contact force N (N)"),
    VariableSpec("contact_length_m", "output", "Real", "m", "length of the pad in contact (m)"),
    VariableSpec("max_pressure_pa", "output", "Real", "Pa", "maximum contact pressure (Pa)"),
    VariableSpec(
        "disc_displacement_m",
        "output",
        "Real",
        "m",
        "time response: disc displacement y_d about the static equilibrium (m)",
    ),
    VariableSpec(
        "pad_displacement_m",
        "output",
        "Real",
        "m",
        "time response: pad translation y_p at G about the static equilibrium (m)",
    ),
    VariableSpec(
        "pad_rotation_rad",
        "output",
        "Real",
        "rad",
        "time response: pad rotation phi about the static equilibrium (rad)",
    ),
)

#: Every scalar variable of both FMUs, in value-reference order.
VARIABLES: tuple[VariableSpec, ...] = (*PARAMETERS, *INPUTS, *OUTPUTS)

#: Array variables of the FMI 3.0 FMU only: its ``young_modulus_pa`` is the whole cell field
#: (instead of the scalar ``E0``) and its ``nx``/``nz`` become structural parameters.
FMI3_ARRAYS: tuple[VariableSpec, ...] = (
    VariableSpec(
        "young_modulus_pa",
        "parameter",
        "Real",
        "Pa",
        "cell Young moduli E_ij, array (nz, nx), row i along z, column 0 at the leading edge (Pa); "
        "replaces the scalar E0 of FMI 2.0 (E0 is the preset's, or the mean of a field set here)",
    ),
    VariableSpec(
        "column_stiffness_n_per_m",
        "output",
        "Real",
        "N/m",
        "column stiffness k_j = sum_i E_ij dx dz / t of the field in use, array (nx) (N/m)",
    ),
)


def markdown_table() -> str:
    """The variable table of ``docs/fmu.md`` (both FMUs; FMI 3.0 arrays marked)."""
    lines = ["| name | causality | type | unit | description |", "|---|---|---|---|---|"]
    for v in VARIABLES:
        lines.append(f"| `{v.name}` | {v.causality} | {v.kind} | {v.unit or '-'} | {v.description} |")
    for v in FMI3_ARRAYS:
        lines.append(f"| `{v.name}` (FMI 3.0) | {v.causality} | Float64 array | {v.unit} | {v.description} |")
    return "\n".join(lines)
