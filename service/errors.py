"""Errors the routes raise, translated to HTTP responses by handlers in :mod:`service.app`."""

from __future__ import annotations

from collections.abc import Sequence

from sqlalchemy.exc import InterfaceError, OperationalError

from squeal_model import EquilibriumError, FieldError, FieldFileError, InvalidParameterError, SquealError

__all__ = ["DATABASE_ERRORS", "ApiError", "RequestInvalidError", "database_unavailable", "from_core"]

#: What the database driver raises when the database is away (stopped, restarting, unreachable).
DATABASE_ERRORS = (OperationalError, InterfaceError)
DATABASE_RETRY_AFTER_S = 5

_CORE_LOCATIONS = {
    "preset": ("body", "preset"),
    "mu": ("body", "grid", "mu"),
    "sigma_pa": ("body", "grid", "sigma_mpa"),
    "patch_m": ("body", "grid", "patch_mm"),
    "correlation_m": ("body", "grid", "correlation_mm"),
    "kernel": ("body", "grid", "kernel"),
    "marginal": ("body", "grid", "marginal"),
    "n_samples": ("body", "samples"),
    "seed": ("body", "seed"),
    "instability_tolerance": ("body", "tolerance"),
    "mu_start": ("body", "mu_start"),
    "mu_stop": ("body", "mu_stop"),
    "mu_step": ("body", "mu_step"),
    "pair": ("body", "pair"),
}


class ApiError(Exception):
    """An error with an HTTP status and a message (``{"detail": message}``)."""

    def __init__(self, status_code: int, detail: str, headers: dict[str, str] | None = None) -> None:
        super().__init__(detail)
        self.status_code = status_code
        self.detail = detail
        self.headers = headers


class RequestInvalidError(Exception):
    """A request is invalid beyond its schema: a ``422`` in FastAPI's validation-error format."""

    def __init__(self, loc: Sequence[str | int], msg: str) -> None:
        super().__init__(msg)
        self.loc = list(loc)
        self.msg = msg


def database_unavailable(exc: BaseException) -> ApiError:
    """``503`` with ``Retry-After`` for a request that needs the database while it is away."""
    reason = str(getattr(exc, "orig", exc)).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return ApiError(
        503,
        f"the database is unavailable ({reason}); retry in a few seconds",
        {"Retry-After": str(DATABASE_RETRY_AFTER_S)},
    )


def from_core(exc: SquealError, *, grid_prefix: Sequence[str] = ("body", "grid")) -> RequestInvalidError:
    """Translate a core error to a ``422`` naming the request field; the message is passed on verbatim."""
    if isinstance(exc, InvalidParameterError):
        loc = _CORE_LOCATIONS.get(exc.name)
        if loc is None:
            loc = ("body", "params", exc.name)
        elif loc[:2] == ("body", "grid"):
            loc = (*grid_prefix, *loc[2:])
        return RequestInvalidError(loc, str(exc))
    if isinstance(exc, (FieldError, FieldFileError)):
        return RequestInvalidError(("body", "field"), str(exc))
    if isinstance(exc, EquilibriumError):
        return RequestInvalidError(("body",), f"the model has no answer for this request: {exc}")
    return RequestInvalidError(("body",), str(exc))
