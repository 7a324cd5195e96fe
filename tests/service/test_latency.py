"""What keeps status polls quick under load (benchmarks/service_load.py measures it).

- ``GET /v1/studies/{id}`` is answered by a middleware behind the key check, not by FastAPI's
  routing: its answers must be exactly the route's (which still answers the requests that the
  middleware passes on, e.g. those with a body);
- FastAPI's per-route state is built at start-up, not at the first request to each router (a
  stall of every request under way);
- the server runs on httptools and uvloop.
"""

from __future__ import annotations

import re
from typing import Any

import pytest

from service.cli import http_stack

from .conftest import Api, wait_status

BODY = {
    "params": {"nx": 30, "nz": 20},
    "grid": {"mu": [0.3], "sigma_mpa": [0], "patch_mm": [1]},
    "samples": 4,
    "seed": 1,
}

# A request with a body (even empty) is passed on to FastAPI's route.
VIA_ROUTE = {"Content-Length": "0"}


async def test_status_polls_answer_exactly_as_the_route(api: Api) -> None:
    async with api.client() as c, api.client(api.other_key) as other:
        sid = (await c.post("/v1/studies", json=BODY)).json()["id"]
        await wait_status(c, sid, ("succeeded",))
        for client, path in ((c, f"/v1/studies/{sid}"), (other, f"/v1/studies/{sid}"), (c, "/v1/studies/nope")):
            fast = await client.get(path)
            routed = await client.get(path, headers=VIA_ROUTE)
            assert (fast.status_code, fast.json()) == (routed.status_code, routed.json()), path
            assert fast.headers["content-type"] == routed.headers["content-type"] == "application/json"
        mine = await c.get(f"/v1/studies/{sid}")
        assert mine.status_code == 200 and mine.json()["status"] == "succeeded"
        assert (await other.get(f"/v1/studies/{sid}")).status_code == 404
        assert (await c.get(f"/v1/studies/{sid}", headers={"Authorization": "Bearer nope"})).status_code == 401
        # other methods and longer paths are the routes' own
        assert (await c.get(f"/v1/studies/{sid}/result")).status_code == 200
        assert (await c.request("PUT", f"/v1/studies/{sid}")).status_code == 405
        text = (await c.get("/metrics")).text
    # the polls are counted under the route's template, as before
    counts = {
        status: float(n)
        for status, n in re.findall(
            r'squeal_http_request_duration_seconds_count\{method="GET",route="/v1/studies/\{study_id\}",'
            r'status="(\d+)"\} (\S+)',
            text,
        )
    }
    assert counts["404"] == 5.0, counts  # other's poll 3 times (both paths, then once more), "nope" twice
    assert counts["200"] >= 3.0, counts


async def test_the_routes_are_built_before_the_first_request(api: Api, monkeypatch: pytest.MonkeyPatch) -> None:
    routing = pytest.importorskip("fastapi.routing")
    included = getattr(routing, "_IncludedRouter", None)
    if included is None or not hasattr(included, "_build_effective_context"):
        pytest.skip("this FastAPI builds its routes when they are included")
    built: list[Any] = []
    original = included._build_effective_context

    def build(self: Any, route: Any) -> Any:
        built.append(getattr(route, "path", route))
        return original(self, route)

    monkeypatch.setattr(included, "_build_effective_context", build)
    async with api.client() as c:
        assert (await c.post("/v1/sweeps", json={"mu_start": 0.3, "mu_stop": 0.2, "mu_step": 0.1})).status_code == 422
        assert (await c.get("/v1/studies")).status_code == 200
        assert (await c.get("/metrics")).status_code == 200
        assert (await c.get("/")).status_code == 200
    assert built == []


def test_the_server_runs_on_httptools_and_uvloop() -> None:
    assert http_stack() == ("httptools", "uvloop")
