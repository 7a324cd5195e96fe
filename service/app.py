"""The ASGI application: :func:`create_app` wires settings, database, runner and routes."""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import gc
import logging
import threading
import time
from collections.abc import AsyncIterator
from typing import Any

import swagger_ui_bundle  # type: ignore[import-untyped]
from fastapi import FastAPI
from fastapi import params as fastapi_params
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import Request
from starlette.routing import Match
from starlette.types import ASGIApp, Message, Receive, Scope, Send

import squeal_model

from .api import analyses, bodies, health, sensitivity, studies, transients, uq
from .api.deps import KeyCache, authenticate
from .db import make_engine, make_sessionmaker, migrate
from .errors import DATABASE_ERRORS, ApiError, RequestInvalidError, database_unavailable
from .figures import FigureCache
from .jobs import store
from .jobs import uq as uq_jobs
from .jobs.manager import JobManager
from .jobs.reads import StudyReads
from .jobs.runners import open_runner
from .jobs.uq import UQDriver
from .metrics import ServiceMetrics
from .settings import Settings
from .web import router as web_router

__all__ = ["create_app"]

log = logging.getLogger("squeal.service")

_DESCRIPTION = """Monte-Carlo studies of the pin-on-disc squeal model (Magnier, Brunel & Dufrénoy 2014) as
asynchronous jobs. Every endpoint except `/healthz`, `/readyz` and the docs needs
`Authorization: Bearer <key>` (keys from `squeal-service keys create --name NAME`)."""


_KEYED_PREFIXES = ("/v1/", "/ui/api/")


class _Authenticate:
    """Check the API key of every keyed route before its body is read (``401`` at once otherwise)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        if scope["type"] != "http" or not (path.startswith(_KEYED_PREFIXES) or path == "/metrics"):
            await self.app(scope, receive, send)
            return
        authorization = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"authorization"), None)
        try:
            key = await authenticate(scope["app"].state, authorization)
        except ApiError as exc:
            response = JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=exc.headers)
            await response({"type": "http"}, _no_receive, send)
            return
        scope.setdefault("state", {})["api_key"] = key
        await self.app(scope, receive, send)


class _BodyLimit:
    """Reject request bodies larger than ``limit`` bytes with ``413`` (declared or streamed)."""

    def __init__(self, app: ASGIApp, limit: int) -> None:
        self.app, self.limit = app, limit

    async def _reject(self, send: Send, status: int, detail: str) -> None:
        await JSONResponse({"detail": detail}, status_code=status)({"type": "http"}, _no_receive, send)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope["headers"])
        declared = headers.get(b"content-length")
        too_big = f"request body exceeds {self.limit} bytes (SQUEAL_MAX_BODY_BYTES)"
        if declared is not None:
            if not declared.isdigit():
                await self._reject(send, 400, "invalid Content-Length header")
                return
            if int(declared) > self.limit:
                await self._reject(send, 413, too_big)
                return
        if scope["method"] not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        body = bytearray()
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            body += message.get("body", b"")
            if len(body) > self.limit:
                await self._reject(send, 413, too_big)
                return
            if not message.get("more_body", False):
                break
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": bytes(body), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


class _BodyChecks:
    """Check a JSON body when its route reads it: its media type (``415``) and its bounds (``422``).

    The route is known then (``scope["route"]``); the checks run before FastAPI parses and
    validates the body (:mod:`.api.bodies`), and raise an ``HTTPException`` that FastAPI passes on.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._kinds: dict[int, str | None] = {}

    def _kind(self, route: Any) -> str | None:
        """``"form"``, ``"json"`` or ``None`` (no body) for a route."""
        key = id(route)
        if key not in self._kinds:
            dependant = getattr(route, "dependant", None)
            params = list(getattr(dependant, "body_params", []) or [])
            if getattr(route, "body_field", None) is None or not params:
                self._kinds[key] = None
            else:
                form = any(isinstance(p.field_info, fastapi_params.Form) for p in params)
                self._kinds[key] = "form" if form else "json"
        return self._kinds[key]

    def _check(self, scope: Scope, body: bytes) -> None:
        kind = self._kind(scope.get("route"))
        if kind != "json" or not body:
            return
        content_type = next((v.decode("latin-1") for k, v in scope["headers"] if k == b"content-type"), None)
        given = bodies.media_type(content_type)
        if kind == "json":
            if content_type is not None and not bodies.is_json(content_type):
                raise StarletteHTTPException(
                    415, f"the body must be JSON (Content-Type: application/json), got {given or 'no media type'!r}"
                )
            try:
                bodies.check_json(body)
            except RequestInvalidError as exc:
                raise StarletteHTTPException(
                    422,
                    [{"loc": exc.loc, "msg": exc.msg, "type": "value_error"}],  # type: ignore[arg-type]
                ) from None
        # a form route reads no body of another media type: its own dependency answers 415
        # (:func:`.api.bodies.form_body`)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in ("POST", "PUT", "PATCH"):
            await self.app(scope, receive, send)
            return
        first = True

        async def checked() -> Message:
            nonlocal first
            if not first:
                return await receive()
            first = False
            body = bytearray()
            while True:
                message = await receive()
                if message["type"] != "http.request":
                    return message
                body += message.get("body", b"")
                if not message.get("more_body", False):
                    break
            self._check(scope, bytes(body))
            return {"type": "http.request", "body": bytes(body), "more_body": False}

        await self.app(scope, checked, send)


@dataclasses.dataclass(frozen=True)
class _RouteName:
    """What the latency histogram reads of a route: its path template."""

    path: str


_STATUS_ROUTE = _RouteName("/v1/studies/{study_id}")


class _StatusPolls:
    """Answer ``GET /v1/studies/{id}``, the route every client polls, without FastAPI's routing.

    Under load the time of a status poll went to the framework, not to its work (a snapshot read
    and its JSON rendered once per snapshot, :class:`.jobs.reads.StudyReads`): matching the path
    against every route in turn, the exception and dependency layers, building a ``Request``. This
    middleware, behind the key check, answers exactly what the route does (``200`` with the
    study, ``404``, ``503`` when the database is away) and names the route in ``scope`` for the
    latency histogram. Anything else (another method, a body, a ``root_path``) goes the usual way.
    """

    _PREFIX = "/v1/studies/"

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path: str = scope.get("path", "")
        if (
            scope["type"] != "http"
            or scope["method"] != "GET"
            or not path.startswith(self._PREFIX)
            or "/" in path[len(self._PREFIX) :]
            or len(path) == len(self._PREFIX)
            or scope.get("root_path")
            or any(k == b"content-length" or k == b"transfer-encoding" for k, _ in scope["headers"])
        ):
            await self.app(scope, receive, send)
            return
        state = scope["app"].state
        scope["route"] = _STATUS_ROUTE
        study_id = path[len(self._PREFIX) :]
        key = scope["state"]["api_key"]
        reads: StudyReads = state.reads
        try:
            study = await reads.get(study_id)
        except DATABASE_ERRORS as exc:
            error = database_unavailable(exc)
            response: Response = JSONResponse(
                {"detail": error.detail}, status_code=error.status_code, headers=error.headers
            )
        else:
            if study is None or study.key_id != key.id:
                response = JSONResponse({"detail": f"no study {study_id!r} for this API key"}, status_code=404)
            else:
                body = reads.rendered(study, lambda s: studies.study_public(s).model_dump_json())
                response = Response(body, media_type="application/json")
        await response(scope, receive, send)


async def _no_receive() -> Message:
    return {"type": "http.disconnect"}


_HTTP_METHODS = frozenset(("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "CONNECT", "TRACE"))


class _Latency:
    """Observe each request's latency in the app's histogram, labelled by route template."""

    def __init__(self, app: ASGIApp, metrics: ServiceMetrics) -> None:
        self.app, self.metrics = app, metrics
        self._children: dict[tuple[str, str, str], Any] = {}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = 500

        async def send_wrapper(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            path = getattr(route, "path", None) or "unmatched"
            # bounded labels: any method outside HTTP's own is "other", any path outside the routes "unmatched"
            method = scope["method"] if scope["method"] in _HTTP_METHODS else "other"
            status_label = str(status) if 100 <= status <= 599 else "other"
            labels = (method, path, status_label)
            child = self._children.get(labels)
            if child is None:  # bounded: HTTP's methods x the routes x the status codes
                child = self._children[labels] = self.metrics.latency.labels(*labels)
            child.observe(time.perf_counter() - start)


def _allowed_methods(app: FastAPI, scope: Scope) -> list[str]:
    """The methods some route of ``scope``'s path answers (the ``Allow`` header of a 405)."""
    return [
        method
        for method in ("GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS")
        if any(route.matches({**scope, "method": method})[0] == Match.FULL for route in app.router.routes)
    ]


_ERROR_REF = "#/components/schemas/ErrorPublic"


def _document_400s(app: FastAPI) -> None:
    """Add the ``400`` that every operation with a body can answer to the OpenAPI document."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            doc = build()
            for item in doc.get("paths", {}).values():
                for op in item.values():
                    if isinstance(op, dict) and "requestBody" in op:
                        op["responses"].setdefault(
                            "415",
                            {
                                "description": "the body's media type is not the one the operation takes",
                                "content": {
                                    "application/json": {"schema": {"$ref": "#/components/schemas/ErrorPublic"}}
                                },
                            },
                        )
                        op["responses"].setdefault(
                            "400",
                            {
                                "description": "undecodable body (e.g. a broken multipart form) or invalid "
                                "Content-Length",
                                "content": {
                                    "application/json": {"schema": {"$ref": "#/components/schemas/ErrorPublic"}}
                                },
                            },
                        )
            _document_links(doc)
            app.openapi_schema = doc
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]


#: OpenAPI links of a submitted study (``202`` of ``POST /v1/studies``): its id is the ``study_id``
#: of these operations (clients and schemathesis' stateful tests follow them).
_STUDY_LINKS = {
    "GetStudy": ("get", "/v1/studies/{study_id}", "its status and progress"),
    "FollowStudy": ("get", "/v1/studies/{study_id}/events", "its progress as Server-Sent Events"),
    "GetStudyResult": ("get", "/v1/studies/{study_id}/result", "its result once it has ended"),
    "GetStudyResultCsv": ("get", "/v1/studies/{study_id}/result.csv", "its result as CSV once it has ended"),
    "GetStudyFigure": ("get", "/v1/studies/{study_id}/figures/{name}.png", "a figure of its result"),
    "CancelStudy": ("delete", "/v1/studies/{study_id}", "cancel it"),
}


def _document_links(doc: dict[str, Any]) -> None:
    """Add the links from a submitted study to the operations on it."""
    paths = doc.get("paths", {})
    created = paths.get("/v1/studies", {}).get("post", {}).get("responses", {}).get("202")
    if created is None:
        return
    links = created.setdefault("links", {})
    for name, (method, path, what) in _STUDY_LINKS.items():
        op = paths.get(path, {}).get(method)
        if op is not None and "operationId" in op:
            links[name] = {
                "operationId": op["operationId"],
                "parameters": {"study_id": "$response.body#/id"},
                "description": f"the `id` of the answer is the `study_id` of {method.upper()} {path}: {what}",
            }


def _offline_docs(app: FastAPI) -> None:
    """``/docs``: Swagger UI from the ``swagger-ui-bundle`` package (no CDN, so it works offline)."""
    app.mount("/docs/static", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="swagger-ui")

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="squeal service - API",
            swagger_js_url="/docs/static/swagger-ui-bundle.js",
            swagger_css_url="/docs/static/swagger-ui.css",
            swagger_favicon_url="/docs/static/favicon-32x32.png",
        )


def _warm_routes(routes: Any) -> None:
    """Build FastAPI's per-route state of every included router now, before the first request.

    FastAPI builds it lazily, for all the routes of a router at the first request that reaches
    that router: 170 ms with the GIL held on the 2-core machine (pydantic schemas of every route),
    a stall of every request under way, at the first sweep, list or ``/metrics`` after a start.
    Uses FastAPI's lazily built lists where this version has them; a no-op otherwise.
    """
    for route in routes:
        candidates = getattr(route, "effective_candidates", None)
        if callable(candidates):
            _warm_routes(candidates())
            low_priority = getattr(route, "effective_low_priority_routes", None)
            if callable(low_priority):
                low_priority()


def create_app(settings: Settings | None = None, *, freeze_gc: bool = False) -> FastAPI:
    """Build the service.

    Parameters
    ----------
    settings
        Configuration; read from the ``SQUEAL_*`` environment when ``None``.
    freeze_gc
        After start-up, take the objects alive then out of the cyclic garbage collector's sight
        (:func:`gc.freeze`; for the server process). The libraries leave millions of long-lived
        objects, and every full collection walked them all: a pause of 40-160 ms of the event loop
        on the 2-core machine, the longest stalls under load.

    Returns
    -------
    fastapi.FastAPI
        On start-up the app migrates the database, opens the runner and resumes
        unfinished studies; on shutdown it stops them (they resume at the next start).
    """
    settings = settings or Settings()
    metrics = ServiceMetrics()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = make_engine(settings.database_url)
        await asyncio.to_thread(migrate, engine)
        sessions = make_sessionmaker(engine)
        with contextlib.ExitStack() as stack:
            runner = await asyncio.to_thread(stack.enter_context, open_runner(settings))
            reads = StudyReads(sessions)
            stack.callback(reads.close)
            manager = JobManager(
                sessions,
                runner,
                on_write=reads.refresh,
                save_chunks_with=reads.save_chunks,
                sync_limit=settings.sync_limit(),
                sync_timeout_s=settings.sync_timeout_s,
            )
            metrics.watch_jobs(
                lambda: store.count_by_status(sessions), lambda: manager.samples_total, manager.rate.per_second
            )
            metrics.watch_sync(
                lambda: manager.sync.running, lambda: dict(manager.sync.abandoned), lambda: dict(manager.sync.stopped)
            )
            metrics.watch_uq(lambda: uq_jobs.count_by_status(sessions))
            app.state.settings = settings
            app.state.sessions = sessions
            app.state.manager = manager
            app.state.reads = reads
            app.state.metrics = metrics
            app.state.uq = UQDriver(sessions, runner)
            await manager.start()
            await app.state.uq.start()
            _warm_routes(app.router.routes)
            await run_in_threadpool(lambda: None)  # anyio's thread machinery is imported at its first use
            if freeze_gc:
                gc.collect()
                gc.freeze()
            try:
                yield
            finally:
                await app.state.uq.stop()
                await manager.stop()
                await asyncio.to_thread(stack.close)
                engine.dispose()

    app = FastAPI(
        title="squeal service",
        version=squeal_model.__version__,
        description=_DESCRIPTION,
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    _offline_docs(app)
    _document_400s(app)
    app.include_router(health.router)
    app.include_router(studies.router)
    app.include_router(analyses.router)
    app.include_router(sensitivity.router)
    app.include_router(transients.router)
    app.include_router(uq.router)
    app.include_router(web_router)

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError) -> JSONResponse:
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=exc.headers)

    async def _database_away(request: Request, exc: Exception) -> JSONResponse:
        error = database_unavailable(exc)
        return JSONResponse({"detail": error.detail}, status_code=error.status_code, headers=error.headers)

    for database_error in DATABASE_ERRORS:
        app.add_exception_handler(database_error, _database_away)

    @app.exception_handler(RequestInvalidError)
    async def _invalid(request: Request, exc: RequestInvalidError) -> JSONResponse:
        return JSONResponse({"detail": [{"loc": exc.loc, "msg": exc.msg, "type": "value_error"}]}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        headers = dict(exc.headers or {})
        if exc.status_code == 405:  # name the methods of every route of this path, not only of the first
            headers["Allow"] = ", ".join(_allowed_methods(request.app, request.scope))
        return await http_exception_handler(request, StarletteHTTPException(exc.status_code, exc.detail, headers))

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
        # The offending input is not echoed: it may hold NaN or infinity, which JSON cannot carry.
        # At most MAX_ERRORS entries: the first errors, then how many more there are.
        found, cap = exc.errors(), bodies.MAX_ERRORS
        shown = found if len(found) <= cap else found[: cap - 1]
        errors = [{"loc": list(e["loc"]), "msg": e["msg"], "type": e["type"]} for e in shown]
        if len(found) > cap:
            more = len(found) - len(shown)
            errors.append({"loc": ["body"], "msg": f"and {more} more errors", "type": "too_many_errors"})
        return JSONResponse({"detail": errors}, status_code=422)

    @app.exception_handler(Exception)
    async def _unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.exception("unexpected error on %s %s", request.method, request.url.path)
        return JSONResponse({"detail": f"internal error ({type(exc).__name__}); see the service log"}, 500)

    app.add_middleware(_BodyChecks)
    app.add_middleware(_BodyLimit, limit=settings.max_body_bytes)
    app.add_middleware(_StatusPolls)
    app.add_middleware(_Authenticate)
    app.add_middleware(_Latency, metrics=metrics)
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.key_cache = KeyCache()
    app.state.figures = FigureCache()
    app.state.stopping = threading.Event()  # set when the server begins to shut down (SIGTERM)
    return app
