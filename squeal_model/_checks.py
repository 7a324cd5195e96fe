"""Validation of scalar inputs: the one place that checks a number's type, finiteness and range.

Every module of the core, the FMU adapter and the CLI check scalar inputs with
:func:`real` and :func:`whole`, so that every face rejects a bad value with the same
words: ``name: must be ..., got ...`` (an :class:`~squeal_model.errors.InvalidParameterError`).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidParameterError

__all__ = ["non_negative_real", "real", "whole"]

_REAL_TYPES = (int, float, np.integer, np.floating)
_WHOLE_TYPES = (int, np.integer)


def _rule(minimum: float | None, maximum: float | None, positive: bool) -> str:
    parts = ["positive"] if positive else []
    parts += [f"{op} {bound:g}" for op, bound in ((">=", minimum), ("<=", maximum)) if bound is not None]
    return " and ".join(parts)


def real(
    name: str,
    value: object,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    positive: bool = False,
    what: str = "",
) -> float:
    """Return ``value`` as a finite float, or raise InvalidParameterError naming ``name``.

    Parameters
    ----------
    name
        The input's name in the message (``"mu"``, ``"sigma_pa"``...).
    value
        The value as given (a bool or a string is rejected).
    minimum, maximum
        Inclusive bounds.
    positive
        Require ``value > 0``.
    what
        Names the quantity in the message (``"friction coefficient"``).
    """
    if isinstance(value, bool) or not isinstance(value, _REAL_TYPES):
        raise InvalidParameterError(name, f"must be a number, got {value!r}")
    label = f"{what} " if what else ""
    rule = _rule(minimum, maximum, positive)
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the floats (a 401-digit one)
        raise InvalidParameterError(
            name, f"{label}must be finite{' and ' + rule if rule else ''}, got an integer beyond the floats (1.8e308)"
        ) from None
    if not math.isfinite(number):
        raise InvalidParameterError(name, f"{label}must be finite{' and ' + rule if rule else ''}, got {value}")
    if (
        (positive and number <= 0)
        or (minimum is not None and number < minimum)
        or (maximum is not None and number > maximum)
    ):
        text = rule if positive or maximum is not None else f"finite and {rule}"
        raise InvalidParameterError(name, f"{label}must be {text}, got {number:g}")
    return number


def whole(name: str, value: object, *, minimum: int | None = None, maximum: int | None = None, what: str = "") -> int:
    """Return ``value`` as an int, or raise InvalidParameterError unless it is a whole number in range."""
    label = f"{what} " if what else ""
    rule = _rule(minimum, maximum, False)
    bounds = f" {rule}" if rule else ""
    if (
        isinstance(value, bool)
        or not isinstance(value, _WHOLE_TYPES)
        or (minimum is not None and value < minimum)
        or (maximum is not None and value > maximum)
    ):
        raise InvalidParameterError(name, f"{label}must be a whole number{bounds}, got {value!r}")
    return int(value)


def non_negative_real(name: str, value: object, *, what: str = "") -> float:
    """Return ``value`` as a float, or raise InvalidParameterError unless it is a finite number >= 0."""
    return real(name, value, minimum=0.0, what=what)
