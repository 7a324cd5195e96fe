"""squeal_model: the semi-analytical pin-on-disc model of Magnier, Brunel & Dufrénoy (2014).

A disc (1 DOF) and a rigid pad (translation + tilt) joined by a grid of contact
springs whose stiffness comes from a heterogeneous Young-modulus field; static
equilibrium with sliding friction and unilateral contact; complex eigenvalue
analysis for mode lock-in; Monte-Carlo studies over random stiffness fields.
"""

from __future__ import annotations

from .analysis import analyse, analyse_many, locate_lock_in, mu_grid, sweep
from .contact import EquilibriumBatch, assemble_stiffness, load_vector, solve_equilibrium_batch
from .errors import (
    CalibrationError,
    CancelledError,
    EquilibriumError,
    FieldError,
    FieldFileError,
    FieldShapeError,
    FieldValueError,
    InvalidParameterError,
    NoContactError,
    SingularSystemError,
    SquealError,
)
from .fields import (
    PatchSampler,
    column_stiffness,
    homogeneous_field,
    sample_cell_modulus,
    sample_column_stiffness,
    truncated_normal_pdf,
    validate_field,
)
from .modes import (
    DEFAULT_INSTABILITY_TOLERANCE,
    DOF_NAMES,
    ModesBatch,
    complex_modes_batch,
    damping_diagonal,
    mass_diagonal,
    state_matrices,
)
from .montecarlo import StudyPoint, run_study, sample_range, summarise, wilson_interval
from .params import PRESETS, ModelParams, make_params, preset_names
from .results import Analysis, Equilibrium, FrequencyStats, LockInWindow, Mode, StudyResult, Sweep
from .sensitivity import Sensitivity, coalescing_pair, sensitivity

__version__ = "0.1.0"

__all__ = [
    "DEFAULT_INSTABILITY_TOLERANCE",
    "DOF_NAMES",
    "PRESETS",
    "Analysis",
    "CalibrationError",
    "CancelledError",
    "Equilibrium",
    "EquilibriumBatch",
    "EquilibriumError",
    "FieldError",
    "FieldFileError",
    "FieldShapeError",
    "FieldValueError",
    "FrequencyStats",
    "InvalidParameterError",
    "LockInWindow",
    "Mode",
    "ModelParams",
    "ModesBatch",
    "NoContactError",
    "PatchSampler",
    "Sensitivity",
    "SingularSystemError",
    "SquealError",
    "StudyPoint",
    "StudyResult",
    "Sweep",
    "analyse",
    "analyse_many",
    "assemble_stiffness",
    "coalescing_pair",
    "column_stiffness",
    "complex_modes_batch",
    "damping_diagonal",
    "homogeneous_field",
    "load_vector",
    "locate_lock_in",
    "make_params",
    "mass_diagonal",
    "mu_grid",
    "preset_names",
    "run_study",
    "sample_cell_modulus",
    "sample_column_stiffness",
    "sample_range",
    "sensitivity",
    "solve_equilibrium_batch",
    "state_matrices",
    "summarise",
    "sweep",
    "truncated_normal_pdf",
    "validate_field",
    "wilson_interval",
]
