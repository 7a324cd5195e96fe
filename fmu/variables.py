"""The variables of the squeal FMUs: one table shared by both FMI versions and the docs.

Each :class:`VariableSpec` names a variable, its causality, type, unit, limits and a
description that states the unit. The slaves register exactly these (plus, for FMI 3.0, the
array variables of :data:`FMI3_ARRAYS`), ``fmu.build`` writes units, :data:`UNIT_DEFINITIONS`,
limits and the :data:`DEFAULT_EXPERIMENT` into both model descriptions, the native C FMU
(``fmu/native``) generates its model description from this table, and ``docs/fmu.md`` shows it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "ALL_OUTPUTS",
    "BASE_VARIABLES",
    "BELOW_ONE",
    "DEFAULT_EXPERIMENT",
    "FMI3_ARRAYS",
    "INPUTS",
    "MAX_CELLS",
    "MODEL_PARAMETERS",
    "OUTPUTS",
    "PARAMETERS",
    "POSITIVE_MINIMUM",
    "TRANSIENT_VARIABLES",
    "UNIT_DEFINITIONS",
    "VARIABLES",
    "VariableSpec",
    "c_host_script",
    "markdown_table",
    "value_references",
]

Causality = Literal["parameter", "structuralParameter", "calculatedParameter", "input", "output"]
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
    minimum, maximum
        Inclusive limits written as the FMI ``min``/``max`` attributes, ``None`` for none. A
        quantity that must be strictly positive has ``minimum =`` :data:`POSITIVE_MINIMUM`, a
        damping ratio ``maximum =`` :data:`BELOW_ONE`: the inclusive forms of ``> 0`` and ``< 1``.
    """

    name: str
    causality: Causality
    kind: Kind
    unit: str
    description: str
    minimum: float | None = None
    maximum: float | None = None


#: Descriptions and units of the model parameters (spec section 7), in declaration order.
#: FMI's ``min``/``max`` are inclusive, so a quantity that must be > 0 declares the smallest positive
#: double (5e-324) as its minimum, and a damping ratio that must be < 1 the largest double below 1:
#: exactly the doubles that initialisation accepts.
POSITIVE_MINIMUM = math.ulp(0.0)
BELOW_ONE = 1.0 - 2.0**-53
_POSITIVE = POSITIVE_MINIMUM
_MAX_SPRINGS = 100_000
#: Largest ``nx * nz`` the FMUs initialise (each cell field of ``nz x nx`` doubles must fit in memory: 80 MB
#: here). The core alone allows 100000 springs along each axis; beyond this product the FMUs' exit of
#: initialisation returns Error with a message.
MAX_CELLS = 10_000_000

MODEL_PARAMETERS: tuple[VariableSpec, ...] = tuple(
    VariableSpec(name, "parameter", kind, unit, description, minimum, maximum)  # type: ignore[arg-type]
    for name, kind, unit, description, minimum, maximum in (
        ("disc_mass_kg", "Real", "kg", "modal mass of the disc M_d, > 0 (kg)", _POSITIVE, None),
        ("disc_stiffness_n_per_m", "Real", "N/m", "modal stiffness of the disc K_d, > 0 (N/m)", _POSITIVE, None),
        ("pad_mass_kg", "Real", "kg", "mass of pad and housing M_p, > 0 (kg)", _POSITIVE, None),
        ("pad_inertia_kg_m2", "Real", "kg.m2", "rotary inertia J of the pad about G, > 0 (kg m^2)", _POSITIVE, None),
        (
            "support_stiffness_1_n_per_m",
            "Real",
            "N/m",
            "support stiffness K_1 at x = c - d/2, >= 0; K_1 + K_2 > 0 (N/m)",
            0.0,
            None,
        ),
        (
            "support_stiffness_2_n_per_m",
            "Real",
            "N/m",
            "support stiffness K_2 at x = c + d/2, >= 0; K_1 + K_2 > 0 (N/m)",
            0.0,
            None,
        ),
        ("support_spacing_m", "Real", "m", "spacing d of the two supports, > 0 (m)", _POSITIVE, None),
        (
            "pad_length_m",
            "Real",
            "m",
            "length L of the friction surface along the sliding direction, > 0 (m)",
            _POSITIVE,
            None,
        ),
        ("pad_width_m", "Real", "m", "width B of the friction surface, > 0 (m)", _POSITIVE, None),
        ("pad_thickness_m", "Real", "m", "height t of the contact springs, > 0 (m)", _POSITIVE, None),
        (
            "young_modulus_pa",
            "Real",
            "Pa",
            "mean Young modulus E0 of the pad material, > 0 (Pa); not together with field_file or "
            "cell_young_modulus_pa",
            _POSITIVE,
            None,
        ),
        (
            "nx",
            "Integer",
            "",
            "number of contact springs along x (sliding direction), 2..100000, nx * nz <= 10000000",
            2,
            _MAX_SPRINGS,
        ),
        (
            "nz",
            "Integer",
            "",
            "number of contact springs along z (across the pad), 2..100000, nx * nz <= 10000000",
            2,
            _MAX_SPRINGS,
        ),
        (
            "friction_arm_m",
            "Real",
            "m",
            "height h of the pad reference point G above the friction interface, >= 0 (m)",
            0.0,
            None,
        ),
        ("pad_offset_m", "Real", "m", "position c of the pad centre relative to G along x (m)", None, None),
        # -- damping (spec section 10) --
        (
            "disc_damping_ratio",
            "Real",
            "",
            "viscous damping ratio zeta_d of the disc, in [0, 1) (dimensionless)",
            0.0,
            BELOW_ONE,
        ),
        (
            "pad_damping_ratio",
            "Real",
            "",
            "viscous damping ratio zeta_p of pad translation, in [0, 1) (dimensionless)",
            0.0,
            BELOW_ONE,
        ),
        (
            "tilt_damping_ratio",
            "Real",
            "",
            "viscous damping ratio zeta_phi of the pad tilt, in [0, 1) (dimensionless)",
            0.0,
            BELOW_ONE,
        ),
        # -- pad geometry (spec section 12) --
        ("chamfer_leading_m", "Real", "m", "chamfer length at the leading edge, no springs there, >= 0 (m)", 0.0, None),
        (
            "chamfer_trailing_m",
            "Real",
            "m",
            "chamfer length at the trailing edge, no springs there, >= 0 (m)",
            0.0,
            None,
        ),
        ("slot_width_m", "Real", "m", "width of a slot across the pad, no springs there, >= 0 (m)", 0.0, None),
        ("slot_position_m", "Real", "m", "x of the slot centre relative to the pad centre (m)", None, None),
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
        "standard deviation of a generated random patch field of the Young modulus, >= 0 (Pa); 0 for none",
        0.0,
    ),
    VariableSpec(
        "field_patch_m", "parameter", "Real", "m", "patch edge of the generated random field, > 0 (m)", _POSITIVE
    ),
    VariableSpec(
        "field_seed",
        "parameter",
        "Integer",
        "",
        "seed of the generated random field (>= 0), as in squeal analyse --seed",
        0,
    ),
    VariableSpec(
        "instability_tolerance",
        "parameter",
        "Real",
        "",
        "a mode is unstable when its growth rate exceeds this factor times |s|, >= 0 (dimensionless)",
        0.0,
    ),
    VariableSpec(
        "initial_disc_displacement_m",
        "parameter",
        "Real",
        "m",
        "disc displacement about the static equilibrium at the start of the time response (m); with "
        "response_model 'nonlinear' it must leave a column in contact",
    ),
    VariableSpec(
        "response_limit_m",
        "parameter",
        "Real",
        "m",
        "response_model 'linear' only: saturation limit of the time response: when |y_d| or |y_p| would exceed "
        "it, the response is scaled down to it and response_saturated is set, > 0 (m)",
        _POSITIVE,
    ),
)

INPUTS: tuple[VariableSpec, ...] = (
    VariableSpec("mu", "input", "Real", "", "friction coefficient, >= 0 (dimensionless)", 0.0),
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
    VariableSpec(
        "response_saturated",
        "output",
        "Boolean",
        "",
        "response_model 'linear' only (always false with 'nonlinear', whose response saturates by itself): true "
        "once the time response has been scaled down to response_limit_m (its amplitude is then no longer the "
        "linear growth; the growth rate outputs still are)",
    ),
)

#: The variables of the nonlinear transient (spec section 15): the parameter that selects the time response
#: and the instantaneous contact outputs. They follow the others in value-reference order (in FMI 3.0 after
#: the arrays too), so the value references of the variables before them are those of earlier versions.
TRANSIENT_VARIABLES: tuple[VariableSpec, ...] = (
    VariableSpec(
        "response_model",
        "parameter",
        "String",
        "",
        "time response: 'nonlinear' (default) integrates the piecewise-linear contact dynamics of spec section 15 "
        "exactly over each step with mu and support_displacement_m held, columns opening and closing; "
        "'linear' propagates the response linearised about the static equilibrium (unbounded inside lock-in, "
        "scaled down at response_limit_m)",
    ),
    VariableSpec(
        "disc_velocity_m_per_s",
        "output",
        "Real",
        "m/s",
        "time response: disc velocity y_d' (m/s)",
    ),
    VariableSpec(
        "dynamic_normal_force_n",
        "output",
        "Real",
        "N",
        "time response: instantaneous total contact force of the springs in contact (N); normal_force_n is the "
        "static equilibrium's",
    ),
    VariableSpec(
        "contact_columns",
        "output",
        "Integer",
        "",
        "time response: number of spring columns in contact now (with response_model 'linear' the equilibrium's: "
        "the linearised response keeps its active set)",
    ),
    VariableSpec(
        "dynamic_contact_length_m",
        "output",
        "Real",
        "m",
        "time response: contact length now, spring columns in contact times dx (m); contact_length_m is the "
        "static equilibrium's",
    ),
)

#: Every scalar variable of both FMUs, in value-reference order.
VARIABLES: tuple[VariableSpec, ...] = (*PARAMETERS, *INPUTS, *OUTPUTS, *TRANSIENT_VARIABLES)
#: The scalar variables before :data:`TRANSIENT_VARIABLES` (FMI 3.0 numbers its arrays after these).
BASE_VARIABLES: tuple[VariableSpec, ...] = (*PARAMETERS, *INPUTS, *OUTPUTS)
#: Outputs of both FMUs (the transient's included).
ALL_OUTPUTS: tuple[VariableSpec, ...] = tuple(v for v in VARIABLES if v.causality == "output")

#: Array variables of the FMI 3.0 FMU only; their dimensions are ``nz``/``nx``, which become
#: structural parameters (UInt64) there.
FMI3_ARRAYS: tuple[VariableSpec, ...] = (
    VariableSpec(
        "cell_young_modulus_pa",
        "parameter",
        "Real",
        "Pa",
        "cell Young moduli E_ij of the pad, array (nz, nx), row i along z, column 0 at the leading edge, >= 0 and "
        "not all 0 (Pa); when set it is the field and young_modulus_pa (E0) reads as its mean (setting E0 too is "
        "an error)",
        0.0,
    ),
    VariableSpec(
        "column_stiffness_n_per_m",
        "calculatedParameter",
        "Real",
        "N/m",
        "column stiffness k_j = sum_i E_ij dx dz / t of the field in use, array (nx) (N/m)",
    ),
)

#: Units of the variables as FMI ``UnitDefinitions``: SI base-unit exponents (``kg``, ``m``, ``s``, ``rad``).
UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "Pa": {"kg": 1, "m": -1, "s": -2},
    "Hz": {"s": -1},
    "1/s": {"s": -1},
}

#: The model descriptions' ``DefaultExperiment``: at the defaults (``mu = 0.3``, inside the lock-in
#: window, growth about 450 1/s) the linear response's 1e-6 m start grows in 0.02 s to 332 times at the
#: end and an envelope of 482 times (``benchmarks/fmu_default_growth.py``), far below ``response_limit_m``;
#: the default nonlinear response starts above its saturated level (the pad separates at times) and
#: stays near 1e-6 m; 1e-5 s steps give about 23 samples per period of the 4.3 kHz mode.
DEFAULT_EXPERIMENT: dict[str, float] = {"startTime": 0.0, "stopTime": 0.02, "stepSize": 1e-5}


def markdown_table() -> str:
    """The variable table of ``docs/fmu.md`` (both FMUs; FMI 3.0 arrays marked)."""
    lines = ["| name | causality | type | unit | min | max | description |", "|---|---|---|---|---|---|---|"]

    def limit(value: float | None) -> str:
        if value == POSITIVE_MINIMUM:
            return "5e-324 (> 0)"
        if value == BELOW_ONE:
            return "1 - 2^-53 (< 1)"
        return "-" if value is None else f"{value:g}"

    for v in VARIABLES:
        lines.append(
            f"| `{v.name}` | {v.causality} | {v.kind} | {v.unit or '-'} | {limit(v.minimum)} | {limit(v.maximum)} "
            f"| {v.description} |"
        )
    for v in FMI3_ARRAYS:
        lines.append(
            f"| `{v.name}` (FMI 3.0) | {v.causality} | Float64 array | {v.unit} | {limit(v.minimum)} "
            f"| {limit(v.maximum)} | {v.description} |"
        )
    return "\n".join(lines)


def value_references(version: int) -> dict[str, int]:
    """Value reference of every variable of the FMUs of FMI ``version`` (2 or 3), pythonfmu's and native alike.

    FMI 2.0 numbers :data:`VARIABLES` from 0; FMI 3.0 gives 0 to the independent variable ``time``,
    then numbers :data:`BASE_VARIABLES`, :data:`FMI3_ARRAYS` and :data:`TRANSIENT_VARIABLES` from 1.
    """
    if version == 2:
        return {v.name: k for k, v in enumerate(VARIABLES)}
    if version != 3:
        raise ValueError(f"FMI version must be 2 or 3, got {version}")
    return {"time": 0, **{v.name: k for k, v in enumerate((*BASE_VARIABLES, *FMI3_ARRAYS, *TRANSIENT_VARIABLES), 1)}}


def c_host_script() -> str:
    """The FMI call script of the FMI 3.0 C-host example in ``docs/fmu.md``, with its value references."""
    vr = value_references(3)
    lines = [
        ("instantiate", ""),
        (f"set_uint64 {vr['nx']} 30", "nx"),
        (f"set_uint64 {vr['nz']} 20", "nz"),
        ("enter_init", ""),
        ("exit_init", ""),
        (
            f"get_float64 {vr['mode1_frequency_hz']} {vr['mode1_damping_ratio']}",
            "mode1_frequency_hz, mode1_damping_ratio",
        ),
        (f"set_float64 {vr['mu']} -1", "mu < 0: no equilibrium"),
        ("do_step 0 1e-4 => discard", "Discard, outputs kept, terminateSimulation false"),
        (f"set_float64 {vr['mu']} 0.3", ""),
        ("do_step 0 1e-4", "the same step again"),
        (f"set_float64 {vr['pad_mass_kg']} 0.5 => error", "pad_mass_kg after initialisation"),
        ("terminate", ""),
        ("free", ""),
    ]
    return "\n".join(f"{call:<27} # {note}".rstrip(" #") if note else call for call, note in lines) + "\n"
