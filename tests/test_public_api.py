"""The public API of squeal_model is pinned: adding or removing a name is a deliberate change."""

from __future__ import annotations

import importlib

import squeal_model

PUBLIC = [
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


def test_all_is_pinned_and_sorted() -> None:
    assert squeal_model.__all__ == PUBLIC
    # ruff's (isort-style) order: constants, then classes, then functions
    assert squeal_model.__all__ == sorted(squeal_model.__all__, key=lambda n: (not n.isupper(), not n[0].isupper(), n))
    assert len(set(squeal_model.__all__)) == len(squeal_model.__all__)


def test_every_public_name_is_importable() -> None:
    module = importlib.import_module("squeal_model")
    for name in squeal_model.__all__:
        assert getattr(module, name) is not None, name
    namespace: dict[str, object] = {}
    exec("from squeal_model import *", namespace)
    assert set(PUBLIC) <= set(namespace)


def test_version_and_submodules() -> None:
    assert isinstance(squeal_model.__version__, str) and squeal_model.__version__.count(".") >= 2
    for sub in (
        "analysis",
        "cli",
        "contact",
        "errors",
        "field_source",
        "fields",
        "io",
        "modes",
        "montecarlo",
        "params",
        "response",
        "results",
        "sensitivity",
        "transient",
        "uq",
        "paper.targets",
        "paper.campaign",
        "paper.calibration",
    ):
        mod = importlib.import_module(f"squeal_model.{sub}")
        for name in getattr(mod, "__all__", []):
            assert hasattr(mod, name), f"squeal_model.{sub}.{name}"
