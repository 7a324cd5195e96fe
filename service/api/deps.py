"""Dependencies of the routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.concurrency import run_in_threadpool

from ..errors import ApiError
from ..jobs import store
from ..jobs.manager import JobManager
from ..jobs.reads import StudyReads
from ..models import ApiKey
from ..settings import Settings

__all__ = ["CurrentKey", "ManagerDep", "ReadsDep", "SessionsDep", "SettingsDep"]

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


async def current_key(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> ApiKey:
    """The API key of the request (``Authorization: Bearer <key>``); ``401`` when missing or unknown.

    Known keys are cached in the app (keys are never modified once created).
    """
    if credentials is None or credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise ApiError(401, "missing API key: send the header `Authorization: Bearer <key>`", _UNAUTHORISED)
    cache: dict[str, ApiKey] = request.app.state.key_cache
    key = cache.get(credentials.credentials)
    if key is None:
        sessions: store.Sessions = request.app.state.sessions
        key = await run_in_threadpool(store.find_key, sessions, credentials.credentials)
        if key is None:
            raise ApiError(401, "unknown API key", _UNAUTHORISED)
        if len(cache) > 10_000:
            cache.clear()
        cache[credentials.credentials] = key
    return key


CurrentKey = Annotated[ApiKey, Depends(current_key)]
