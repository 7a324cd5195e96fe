"""What the routes of the queued jobs (studies, uncertainty jobs) share: submitting and listing.

Both kinds are stored per API key with the same idempotency and per-key quota, and listed newest
first in pages whose cursor is the sequence number of the next row.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Literal, TypeVar

from fastapi import Query
from starlette.concurrency import run_in_threadpool

from ..errors import ApiError, RequestInvalidError
from ..jobs import store
from ..settings import Settings
from .deps import UNKNOWN_KEY

__all__ = ["MAX_CURSOR", "Cursor", "StatusFilter", "next_cursor", "submit"]

MAX_CURSOR = 2**31 - 1  # sequence numbers are 32-bit integers on every database

Cursor = Annotated[
    int | None, Query(ge=1, le=MAX_CURSOR, description="`next_cursor` of the previous page", examples=[42])
]
"""The ``cursor`` query parameter of a list route: the ``next_cursor`` of the previous page."""

StatusFilter = Literal["queued", "running", "succeeded", "failed", "cancelled"]
"""The statuses a list route can be filtered by."""

_Job = TypeVar("_Job")
_Spec = TypeVar("_Spec")


def next_cursor(nxt: int | None) -> str | None:
    """The ``next_cursor`` of a page: the store's cursor as a string, ``None`` on the last page."""
    return None if nxt is None else str(nxt)


async def submit(
    create: Callable[..., tuple[_Job, bool]],
    sessions: store.Sessions,
    key_id: int,
    spec: _Spec,
    *,
    request_hash: str,
    idempotency_key: str | None,
    settings: Settings,
) -> tuple[_Job, bool]:
    """Store a job with ``create`` (:func:`..jobs.store.create_study` or its like); the job and whether it is new.

    The store's refusals become the answers of the API: a reused ``Idempotency-Key`` with
    another body ``422``, a key at its quota ``429`` (with ``Retry-After``), a key revoked
    meanwhile ``401``.
    """
    try:
        return await run_in_threadpool(
            create,
            sessions,
            key_id,
            spec,
            request_hash=request_hash,
            idempotency_key=idempotency_key,
            max_active=settings.max_running_per_key,
        )
    except store.IdempotencyConflictError as exc:
        raise RequestInvalidError(("header", "Idempotency-Key"), str(exc)) from None
    except store.StudyLimitError as exc:
        raise ApiError(429, str(exc), {"Retry-After": str(settings.retry_after_s)}) from None
    except store.KeyRevokedError:
        raise ApiError(401, UNKNOWN_KEY, {"WWW-Authenticate": "Bearer"}) from None
