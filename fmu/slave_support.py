"""What both slaves share, importable without numpy or scipy.

The slave modules import only pythonfmu/pythonfmu3, the standard library, this module and
:mod:`fmu.variables`; numpy, scipy and the core are imported when an instance is created
(:func:`load_unit`). A missing module then fails ``Instantiate`` with a message instead of
failing the import of the slave module, which pythonfmu3's wrapper does not survive (it
clears the Python error and then uses the missing module: a segmentation fault).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

__all__ = [
    "VERSION_FILE",
    "WRAPPER_MARKER",
    "FmuCallError",
    "StepFailure",
    "classify",
    "describe",
    "has_squeal_wrapper",
    "load_unit",
    "model_version",
]

#: File in the FMU's resources naming the wrapper binary inside: ``squeal`` or ``stock: <reason>``.
WRAPPER_MARKER = "squeal_wrapper.txt"
#: File in the FMU's resources holding the squeal version the FMU was built from.
VERSION_FILE = "squeal_version.txt"


class FmuCallError(Exception):
    """Raised to the wrapper: squeal's wrapper returns status Error with this message."""


class StepFailure:
    """How a failed ``doStep`` is reported: ``discard`` (inputs without equilibrium, overflow) or ``error``."""

    DISCARD = "discard"
    ERROR = "error"


def missing_module_message(exc: ImportError) -> str:
    """Say which module is missing and which Python was searched.

    ``sys.executable`` is not named: inside an embedded interpreter it is the host program or a guess.
    """
    package = (exc.name or "a module").split(".")[0]
    return (
        f"SquealPinOnDisc FMU: cannot import {package!r} ({exc}). The FMU runs in the importer's Python: "
        f"Python {sys.version.split()[0]} with prefix {sys.prefix}, searching sys.path = {sys.path}. "
        "That Python needs numpy and scipy (python -m pip install numpy scipy, or add their site-packages "
        "to PYTHONPATH); squeal_model and fmu travel in the FMU's resources folder."
    )


def model_version(resources: str | None = None) -> str:
    """The squeal version of the FMU.

    Inside an importer's Python the FMU's packages are not an installed distribution, so the
    version is read from :data:`VERSION_FILE` in the FMU's ``resources`` (written by the
    build); without it (at build time), the installed distribution's version
    (``importlib.metadata``), else ``"unknown"``.
    """
    if resources:
        try:
            built = (Path(resources) / VERSION_FILE).read_text(encoding="utf-8").strip()
        except OSError:
            built = ""
        if built:
            return built
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("squeal")
    except PackageNotFoundError:
        return "unknown"


def load_unit(*, fmi3: bool) -> Any:
    """A new :class:`fmu.adapter.SquealUnit`; ``ImportError`` (:func:`missing_module_message`) when it cannot load."""
    try:
        from fmu.adapter import SquealUnit
    except ImportError as exc:
        raise ImportError(missing_module_message(exc)) from exc
    return SquealUnit(fmi3=fmi3)


def has_squeal_wrapper(resources: str | None) -> bool:
    """Whether the FMU carries squeal's wrapper build, which turns a raised exception into status Error."""
    if not resources:
        return False
    try:
        return (Path(resources) / WRAPPER_MARKER).read_text(encoding="utf-8").startswith("squeal")
    except OSError:
        return False


def classify(exc: Exception) -> tuple[str, str]:
    """``(StepFailure kind, message)`` of an exception raised by a step of the unit."""
    from fmu.adapter import FmuStateError, ResponseOverflowError
    from squeal_model import SquealError

    if isinstance(exc, FmuStateError):
        return StepFailure.ERROR, str(exc)
    if isinstance(exc, ResponseOverflowError | SquealError):
        return StepFailure.DISCARD, str(exc)  # the inputs have no analysis, or the step is too long
    return StepFailure.ERROR, f"internal error {type(exc).__name__}: {exc}"


def describe(exc: Exception) -> str:
    """The model's own message for its errors; the type too for anything unexpected."""
    from squeal_model import SquealError

    return str(exc) if isinstance(exc, SquealError) else f"internal error {type(exc).__name__}: {exc}"
