"""Validation of scalar inputs shared by the core's modules."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidParameterError

__all__ = ["non_negative_real"]


def non_negative_real(name: str, value: object, *, what: str = "") -> float:
    """Return ``value`` as a float, or raise InvalidParameterError unless it is a finite number >= 0.

    ``what`` names the quantity in the message (``"friction coefficient"``).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidParameterError(name, f"must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number) or number < 0:
        label = f"{what} " if what else ""
        raise InvalidParameterError(name, f"{label}must be finite and >= 0, got {value}")
    return number
