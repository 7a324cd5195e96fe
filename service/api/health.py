"""Health, readiness and metrics (no API key needed)."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse, Response
from sqlalchemy import text
from starlette.concurrency import run_in_threadpool

from ..schemas import ErrorPublic, HealthPublic
from .deps import CurrentKey, ManagerDep, SessionsDep

__all__ = ["router"]

router = APIRouter(tags=["health"])


@router.get("/healthz", response_model=HealthPublic, summary="Liveness")
async def healthz() -> HealthPublic:
    """The process answers."""
    return HealthPublic(status="ok")


@router.get(
    "/readyz",
    response_model=HealthPublic,
    summary="Readiness",
    responses={503: {"model": HealthPublic, "description": "database or executor unreachable"}},
)
async def readyz(sessions: SessionsDep, manager: ManagerDep) -> JSONResponse:
    """The database answers a query and the executor has live workers (a busy one counts)."""
    checks: dict[str, str] = {}

    def db() -> None:
        with sessions() as s:
            s.execute(text("SELECT 1"))

    try:
        await run_in_threadpool(db)
        checks["database"] = "ok"
    except Exception as exc:
        checks["database"] = f"unreachable: {type(exc).__name__}: {exc}".splitlines()[0]
    try:
        # Not a task: behind a large study it would wait for a free worker (readiness failed under load).
        await asyncio.wait_for(run_in_threadpool(manager.runner.check), timeout=11.0)
        checks["executor"] = "ok"
    except Exception as exc:
        checks["executor"] = f"unreachable: {type(exc).__name__}: {exc}".splitlines()[0]
    ok = all(v == "ok" for v in checks.values())
    body = HealthPublic(status="ok" if ok else "unavailable", checks=checks)
    return JSONResponse(body.model_dump(), status_code=200 if ok else 503)


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={
        200: {"content": {"text/plain": {"schema": {"type": "string"}}}},
        401: {"model": ErrorPublic, "description": "missing or unknown API key"},
    },
)
async def metrics(request: Request, key: CurrentKey) -> Response:
    """Jobs by status, samples per second, request latency (Prometheus text format; needs an API key)."""
    body = await run_in_threadpool(request.app.state.metrics.render)
    return Response(body, media_type="text/plain; version=0.0.4; charset=utf-8")
