"""squeal_model: the semi-analytical pin-on-disc model of Magnier, Brunel & Dufrénoy (2014).

A disc (1 DOF) and a rigid pad (translation + tilt) joined by a grid of contact
springs whose stiffness comes from a heterogeneous Young-modulus field; static
equilibrium with sliding friction and unilateral contact; complex eigenvalue
analysis for mode lock-in; Monte-Carlo studies over random stiffness fields.

"Spec section N" in the docstrings is section N of ``docs/model.md`` in the repository
(the model page of the documentation site), which states the equations implemented here.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any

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
    OutputError,
    SingularSystemError,
    SquealError,
)
from .field_source import (
    ArrayField,
    CorrelatedField,
    FieldSpec,
    FileField,
    HomogeneousField,
    PatchField,
    resolve_field,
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
from .montecarlo import (
    StudyPoint,
    run_studies,
    run_study,
    run_transient_study,
    sample_range,
    summarise,
    wilson_interval,
)
from .params import PRESETS, ModelParams, make_params, preset_names
from .response import propagate, state_matrix, transition_matrix
from .results import (
    Analysis,
    Equilibrium,
    FrequencyStats,
    LockInWindow,
    Mode,
    StudyResult,
    Sweep,
    TransientStudyResult,
)
from .sensitivity import Sensitivity, coalescing_pair, sensitivity
from .transient import TransientResult, TransientState, TransientSystem, advance_transient, transient

if TYPE_CHECKING:  # imported on first use (below): uncertainty propagation needs pydantic, the FMUs do not
    from .uq import UQModel, UQResult, UQSpec, UQUnavailableError, parse_spec, run_uq

_LAZY = {"UQModel", "UQResult", "UQSpec", "UQUnavailableError", "parse_spec", "run_uq"}


def __getattr__(name: str) -> Any:
    """The uncertainty-propagation names, imported from :mod:`squeal_model.uq` when first used."""
    if name in _LAZY:
        from . import uq

        return getattr(uq, name)
    raise AttributeError(f"module 'squeal_model' has no attribute {name!r}")


try:
    #: The installed distribution's version, the one version string of the project (pyproject.toml).
    __version__ = version("squeal")
except PackageNotFoundError:  # pragma: no cover - running from a source tree that was never installed
    __version__ = "0+unknown"

__all__ = [
    "DEFAULT_INSTABILITY_TOLERANCE",
    "DOF_NAMES",
    "PRESETS",
    "Analysis",
    "ArrayField",
    "CalibrationError",
    "CancelledError",
    "CorrelatedField",
    "Equilibrium",
    "EquilibriumBatch",
    "EquilibriumError",
    "FieldError",
    "FieldFileError",
    "FieldShapeError",
    "FieldSpec",
    "FieldValueError",
    "FileField",
    "FrequencyStats",
    "HomogeneousField",
    "InvalidParameterError",
    "LockInWindow",
    "Mode",
    "ModelParams",
    "ModesBatch",
    "NoContactError",
    "OutputError",
    "PatchField",
    "PatchSampler",
    "Sensitivity",
    "SingularSystemError",
    "SquealError",
    "StudyPoint",
    "StudyResult",
    "Sweep",
    "TransientResult",
    "TransientState",
    "TransientStudyResult",
    "TransientSystem",
    "UQModel",
    "UQResult",
    "UQSpec",
    "UQUnavailableError",
    "advance_transient",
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
    "parse_spec",
    "preset_names",
    "propagate",
    "resolve_field",
    "run_studies",
    "run_study",
    "run_transient_study",
    "run_uq",
    "sample_cell_modulus",
    "sample_column_stiffness",
    "sample_range",
    "sensitivity",
    "solve_equilibrium_batch",
    "state_matrices",
    "state_matrix",
    "summarise",
    "sweep",
    "transient",
    "transition_matrix",
    "truncated_normal_pdf",
    "validate_field",
    "wilson_interval",
]
