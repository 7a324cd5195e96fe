"""The Server-Sent Event stream of a job (``/v1/studies/{id}/events``, ``/v1/uq/{id}/events``).

One helper serves every job route, so that what a stream promises (progress, its end, the
server's shutdown, the revocation of its key) holds for all of them alike.
"""

from __future__ import annotations

import asyncio
import json
import threading
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any, Protocol

from fastapi import Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from ..errors import DATABASE_ERRORS
from ..jobs import store
from ..schemas import Progress
from .deps import UNKNOWN_KEY

__all__ = ["EVENT_NAMES", "KEEP_ALIVE_S", "KEY_RECHECK_S", "JobView", "event_stream", "events_responses"]

#: How often an open event stream checks that its key is still valid (s).
KEY_RECHECK_S = 1.0
#: A comment line is sent after this long without an event (s).
KEEP_ALIVE_S = 15.0
#: The events a stream sends.
EVENT_NAMES = ("progress", "end", "stopping", "revoked")


class JobView(Protocol):
    """The public view of a job, as the stream sends it."""

    @property
    def status(self) -> str:
        """``queued``, ``running`` or one of :data:`..jobs.store.TERMINAL`."""
        ...

    @property
    def progress(self) -> Progress:
        """Work done of the total."""
        ...

    def model_dump_json(self) -> str:
        """The view as JSON (an event's data)."""
        ...


#: The data of a ``revoked`` event.
_REVOKED: dict[str, Any] = {
    "type": "object",
    "required": ["id", "detail"],
    "properties": {
        "id": {"type": "string", "description": "the job's id"},
        "detail": {"type": "string", "description": "why the stream ended (the key is no longer valid)"},
    },
    "additionalProperties": False,
}


def events_responses(schema: str, job: str) -> dict[int | str, dict[str, Any]]:
    """The OpenAPI ``200`` answer of an event stream whose ``data`` is ``schema`` (``job``: "study", ...)."""
    return {
        200: {
            "description": (
                f"Server-Sent Events, each `event: NAME` and `data: JSON` (a `{schema}` object): `progress` "
                f"whenever the progress changes, then one `end` (the {job} has ended), `stopping` (the server "
                f"shuts down; the {job} resumes at its next start) or `revoked` (the API key was revoked "
                f'meanwhile; data: `{{"id", "detail"}}`, within {KEY_RECHECK_S:g} s). Comment lines '
                f"`: keep-alive` every {KEEP_ALIVE_S:g} s."
            ),
            "content": {
                "text/event-stream": {
                    # Open API 3.1: `schema` of an event stream describes one event; its `data` is a job
                    # status, except for `revoked`, whose data is `{"id", "detail"}`
                    "schema": {
                        "type": "object",
                        "required": ["event", "data"],
                        "properties": {
                            "event": {"type": "string", "enum": list(EVENT_NAMES)},
                            "data": {"type": "string", "contentMediaType": "application/json"},
                        },
                        "oneOf": [
                            {
                                "properties": {
                                    "event": {"enum": [e for e in EVENT_NAMES if e != "revoked"]},
                                    "data": {
                                        "description": f"the {job} status (a `{schema}` object) as JSON",
                                        "contentSchema": {"$ref": f"#/components/schemas/{schema}"},
                                    },
                                },
                            },
                            {
                                "properties": {
                                    "event": {"const": "revoked"},
                                    "data": {
                                        "description": f"the {job}'s id and why the stream ended, as JSON",
                                        "contentSchema": _REVOKED,
                                    },
                                },
                            },
                        ],
                    },
                    "example": 'event: progress\ndata: {"id": "...", "status": "running", ...}\n\n',
                }
            },
        }
    }


def event_stream(
    request: Request,
    job_id: str,
    key_id: int,
    read: Callable[[], Awaitable[JobView | None]],
    *,
    poll_s: float = 0.25,
) -> StreamingResponse:
    """Stream a job's progress until it ends, the server stops, the key is revoked or the client leaves.

    ``read`` returns the job's public view, or ``None`` once it is gone (or not the key's): the
    stream then ends without an event. Events: ``progress`` whenever ``(status, progress.done)``
    changes, then one of ``end`` (the job has ended), ``stopping`` (the server shuts down) or
    ``revoked`` (the key is no longer valid; checked every :data:`KEY_RECHECK_S` seconds).
    """
    stopping: threading.Event = request.app.state.stopping
    sessions: store.Sessions = request.app.state.sessions

    async def key_valid() -> bool:
        try:
            return bool(await run_in_threadpool(store.key_is_valid, sessions, key_id))
        except DATABASE_ERRORS:
            return True  # a database hiccup is not a revocation; the next check decides

    async def events() -> AsyncIterator[str]:
        last: tuple[str, int] | None = None
        idle = 0.0
        since_check = 0.0
        while True:
            if since_check >= KEY_RECHECK_S:
                since_check = 0.0
                if not await key_valid():
                    yield f"event: revoked\ndata: {json.dumps({'id': job_id, 'detail': UNKNOWN_KEY})}\n\n"
                    return
            view = await read()
            if view is None:
                return
            state = (view.status, view.progress.done)
            if view.status in store.TERMINAL:
                yield f"event: end\ndata: {view.model_dump_json()}\n\n"
                return
            if stopping.is_set():
                yield f"event: stopping\ndata: {view.model_dump_json()}\n\n"
                return
            if state != last:
                yield f"event: progress\ndata: {view.model_dump_json()}\n\n"
                last, idle = state, 0.0
            elif idle >= KEEP_ALIVE_S:
                yield ": keep-alive\n\n"
                idle = 0.0
            if await request.is_disconnected():
                return
            await asyncio.sleep(poll_s)
            idle += poll_s
            since_check += poll_s

    return StreamingResponse(
        events(), media_type="text/event-stream", headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
    )
