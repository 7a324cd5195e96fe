"""A revoked key's open event stream ends (issue 23, item 10), without waiting for its study or UQ job.

httpx's ASGI transport hands a response over only when it is complete, so the stream is read here
from the ASGI ``send`` calls themselves, as a server would pass them on.
"""

from __future__ import annotations

import asyncio
import threading
from typing import Any

import pytest

from service.jobs import store

from .conftest import Api

pytestmark = pytest.mark.service

HANG_GUARD_S = 120.0


async def _stream_events(api: Api, path: str, out: asyncio.Queue[str | None]) -> None:
    """Run a GET of ``path`` through the app, putting each SSE event name on ``out`` (``None`` at the end)."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "GET",
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "query_string": b"",
        "root_path": "",
        "headers": [(b"host", b"test"), (b"authorization", f"Bearer {api.key}".encode())],
        "client": ("127.0.0.1", 1),
        "server": ("test", 80),
    }
    disconnect = asyncio.Event()

    async def receive() -> dict[str, Any]:
        if not getattr(receive, "sent", False):
            receive.sent = True  # type: ignore[attr-defined]
            return {"type": "http.request", "body": b"", "more_body": False}
        await disconnect.wait()
        return {"type": "http.disconnect"}

    async def send(message: dict[str, Any]) -> None:
        if message["type"] == "http.response.start":
            assert message["status"] == 200, message
        elif message["type"] == "http.response.body":
            for line in message.get("body", b"").decode().splitlines():
                if line.startswith("event: "):
                    await out.put(line[len("event: ") :])
            if not message.get("more_body", False):
                await out.put(None)

    try:
        await api.app(scope, receive, send)
    finally:
        disconnect.set()


_SUBMITS = {
    # route: a body whose job cannot progress while the inline runner's one thread is held
    "studies": {
        "grid": {"mu": [0.3], "sigma_mpa": [500], "patch_mm": [1.5]},
        "samples": 64,
        "seed": 1,
        "params": {"nx": 30, "nz": 20},
    },
    "uq": {
        "spec": {"params": {"nx": 30, "nz": 20}, "inputs": {"mu": {"dist": "uniform", "low": 0.2, "high": 0.4}}},
        "samples": 64,
        "seed": 1,
    },
}


@pytest.mark.parametrize("route", list(_SUBMITS))
async def test_a_revoked_keys_event_stream_ends_with_a_revoked_event(api: Api, route: str) -> None:
    manager = api.app.state.manager
    release = threading.Event()
    blocker = manager.runner.submit(release.wait)  # the inline runner's one thread: the job cannot progress
    try:
        async with api.client() as c:
            r = await c.post(f"/v1/{route}", json=_SUBMITS[route])
            assert r.status_code == 202, r.text
            sid = r.json()["id"]
        events: asyncio.Queue[str | None] = asyncio.Queue()
        reader = asyncio.create_task(_stream_events(api, f"/v1/{route}/{sid}/events", events))
        # HANG_GUARD_S only turns a stream that never ends (the old code's) into a failure; no pass waits on it
        assert await asyncio.wait_for(events.get(), HANG_GUARD_S) == "progress"  # the stream is open
        key = store.find_key(api.app.state.sessions, api.key)
        assert key is not None
        store.revoke_key(api.app.state.sessions, key.id)
        rest = []
        while (name := await asyncio.wait_for(events.get(), HANG_GUARD_S)) is not None:
            rest.append(name)
        await reader
        # the stream ended by itself, on the revocation, while the job still waits for its worker
        assert rest and rest[-1] == "revoked", rest
        assert not blocker.done()
    finally:
        release.set()
        blocker.result()
