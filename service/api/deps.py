"""Dependencies of the routes, as ``Annotated`` aliases."""

from __future__ import annotations

import time
from typing import Annotated, Any

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from ..errors import DATABASE_ERRORS, ApiError, database_unavailable
from ..jobs import store
from ..jobs.manager import JobManager
from ..jobs.reads import StudyReads
from ..models import ApiKey
from ..settings import Settings

__all__ = [
    "CurrentKey",
    "KeyCache",
    "ManagerDep",
    "ReadsDep",
    "SessionsDep",
    "SettingsDep",
    "authenticate",
    "request_key",
]

_bearer = HTTPBearer(auto_error=False, description="an API key from `squeal-service keys create --name NAME`")


async def get_settings(request: Request) -> Settings:
    """The settings the app was created with."""
    settings: Settings = request.app.state.settings
    return settings


async def get_sessions(request: Request) -> store.Sessions:
    """The database session factory."""
    sessions: store.Sessions = request.app.state.sessions
    return sessions


async def get_manager(request: Request) -> JobManager:
    """The job manager."""
    manager: JobManager = request.app.state.manager
    return manager


async def get_reads(request: Request) -> StudyReads:
    """The coalesced reader of study rows."""
    reads: StudyReads = request.app.state.reads
    return reads


SettingsDep = Annotated[Settings, Depends(get_settings)]
ReadsDep = Annotated[StudyReads, Depends(get_reads)]
SessionsDep = Annotated[store.Sessions, Depends(get_sessions)]
ManagerDep = Annotated[JobManager, Depends(get_manager)]

_UNAUTHORISED = {"WWW-Authenticate": "Bearer"}
MISSING_KEY = "missing API key: send the header `Authorization: Bearer <key>`"
UNKNOWN_KEY = "unknown API key"  # also a revoked or deleted one
KEY_CACHE_TTL_S = 2.0
"""How long a checked key is trusted without asking the database again (a revoked key is
refused within this time)."""


class KeyCache:
    """Keys checked in the last :data:`KEY_CACHE_TTL_S` seconds (unknown keys are never cached)."""

    def __init__(self, ttl_s: float = KEY_CACHE_TTL_S) -> None:
        self._ttl = ttl_s
        self._keys: dict[str, tuple[float, ApiKey]] = {}

    def get(self, token: str) -> ApiKey | None:
        """The cached key of ``token`` if it was checked recently."""
        hit = self._keys.get(token)
        if hit is None or time.monotonic() - hit[0] > self._ttl:
            return None
        return hit[1]

    def put(self, token: str, key: ApiKey) -> None:
        """Remember ``token`` as checked now."""
        if len(self._keys) > 10_000:
            self._keys.clear()
        self._keys[token] = (time.monotonic(), key)


def bearer_token(authorization: str | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, or ``None``."""
    if not authorization:
        return None
    scheme, _, token = authorization.partition(" ")
    token = token.strip()
    if scheme.lower() != "bearer" or not token:
        return None
    return token


async def authenticate(state: Any, authorization: str | None) -> ApiKey:
    """The valid API key of an ``Authorization`` header; ``401`` when missing, unknown or revoked.

    ``state`` is the app state (its ``key_cache`` and ``sessions``).
    """
    token = bearer_token(authorization)
    if token is None:
        raise ApiError(401, MISSING_KEY, _UNAUTHORISED)
    cache: KeyCache = state.key_cache
    key = cache.get(token)
    if key is None:
        sessions: store.Sessions = state.sessions
        try:
            key = await run_in_threadpool(store.find_key, sessions, token)
        except DATABASE_ERRORS as exc:
            raise database_unavailable(exc) from None
        if key is None:
            raise ApiError(401, UNKNOWN_KEY, _UNAUTHORISED)
        cache.put(token, key)
    return key


async def current_key(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> ApiKey:
    """The API key of the request (``Authorization: Bearer <key>``); ``401`` when missing, unknown or revoked.

    The app's authentication middleware has usually checked it already, before the body was read.
    """
    key: ApiKey | None = request.scope.get("state", {}).get("api_key")
    if key is not None:
        return key
    return await authenticate(request.app.state, request.headers.get("authorization"))


async def request_key(request: Request) -> ApiKey:
    """:func:`current_key` without FastAPI's dependency machinery (for the hottest routes)."""
    key: ApiKey | None = request.scope.get("state", {}).get("api_key")
    if key is not None:
        return key
    return await authenticate(request.app.state, request.headers.get("authorization"))


CurrentKey = Annotated[ApiKey, Depends(current_key)]
