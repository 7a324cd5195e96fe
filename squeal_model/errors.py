"""The exception tree of squeal_model.

Every error raised on purpose by the library derives from :class:`SquealError`
and also from the matching builtin, so callers may catch either::

    SquealError
    ├── InvalidParameterError (ValueError)     a model or study parameter is out of range
    ├── FieldError (ValueError)                a stiffness field is unusable
    │   ├── FieldShapeError                    wrong array shape
    │   └── FieldValueError                    non-finite or negative moduli
    ├── FieldFileError (ValueError)            a field file is missing or malformed
    ├── EquilibriumError (ArithmeticError)     no static equilibrium
    │   ├── NoContactError                     the pad lifts off completely / no consistent contact
    │   └── SingularSystemError                the stiffness matrix is singular
    ├── CalibrationError (RuntimeError)        a calibration did not converge
    ├── OutputError (OSError)                  an output file or directory cannot be written
    └── CancelledError (RuntimeError)          a study was cancelled by its caller
"""

from __future__ import annotations

__all__ = [
    "CalibrationError",
    "CancelledError",
    "EquilibriumError",
    "FieldError",
    "FieldFileError",
    "FieldShapeError",
    "FieldValueError",
    "InvalidParameterError",
    "NoContactError",
    "OutputError",
    "SingularSystemError",
    "SquealError",
]


class SquealError(Exception):
    """Base class of every error raised on purpose by squeal_model."""


class InvalidParameterError(SquealError, ValueError):
    """A parameter has a value the model cannot use.

    Parameters
    ----------
    name
        The parameter's name as in the specification (``disc_mass_kg``...).
    message
        What is wrong and what is expected.
    """

    def __init__(self, name: str, message: str) -> None:
        super().__init__(f"{name}: {message}")
        self.name = name
        self.message = message

    def __reduce__(self) -> tuple[type[InvalidParameterError], tuple[str, str]]:
        # picklable, so that the error crosses process boundaries (process pools, Dask)
        return (type(self), (self.name, self.message))


class FieldError(SquealError, ValueError):
    """A stiffness field cannot be used."""


class FieldShapeError(FieldError):
    """A stiffness field has the wrong shape."""


class FieldValueError(FieldError):
    """A stiffness field holds non-finite or negative moduli."""


class FieldFileError(SquealError, ValueError):
    """A field file is missing, unreadable or malformed."""


class EquilibriumError(SquealError, ArithmeticError):
    """No static equilibrium exists for the given parameters."""


class NoContactError(EquilibriumError):
    """No consistent contact: the pad lifts off the disc completely."""


class SingularSystemError(EquilibriumError):
    """The static stiffness matrix is singular."""


class CalibrationError(SquealError, RuntimeError):
    """A calibration failed to converge."""


class OutputError(SquealError, OSError):
    """An output file or directory cannot be created or written (disk full, permissions...)."""


class CancelledError(SquealError, RuntimeError):
    """A study was cancelled by its caller."""
