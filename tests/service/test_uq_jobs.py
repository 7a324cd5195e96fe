"""``/v1/uq`` jobs beside the studies: the list."""

from __future__ import annotations

from typing import Any

import pytest

from .conftest import Api
from .test_uq_api import SPEC, wait_uq

pytestmark = pytest.mark.service


def _body(seed: int, samples: int = 8) -> dict[str, Any]:
    return {"spec": SPEC, "method": "mc", "samples": samples, "seed": seed}


async def test_the_list_pages_newest_first_filters_by_status_and_shows_only_the_keys_jobs(api: Api) -> None:
    async with api.client() as c, api.client(api.other_key) as bob:
        ids = [(await c.post("/v1/uq", json=_body(seed))).json()["id"] for seed in range(5)]
        for job_id in ids:
            await wait_uq(c, job_id, ("succeeded",))
        seen, cursor = [], None
        while True:
            params: dict[str, Any] = {"limit": 2} | ({"cursor": cursor} if cursor else {})
            r = await c.get("/v1/uq", params=params)
            assert r.status_code == 200, r.text
            page = r.json()
            assert len(page["data"]) <= 2
            seen += [j["id"] for j in page["data"]]
            cursor = page["next_cursor"]
            if cursor is None:
                break
        assert seen == ids[::-1]
        # each item is the job's status, as GET /v1/uq/{id} answers it
        first = (await c.get("/v1/uq", params={"limit": 1})).json()["data"][0]
        assert first == (await c.get(f"/v1/uq/{ids[-1]}")).json()
        assert len((await c.get("/v1/uq", params={"status": "succeeded"})).json()["data"]) == 5
        assert (await c.get("/v1/uq", params={"status": "running"})).json()["data"] == []
        # another key sees none of them; no key is 401
        assert (await bob.get("/v1/uq")).json() == {"data": [], "next_cursor": None}
        bob_job = (await bob.post("/v1/uq", json=_body(9))).json()["id"]
        assert [j["id"] for j in (await bob.get("/v1/uq")).json()["data"]] == [bob_job]
        assert bob_job not in [j["id"] for j in (await c.get("/v1/uq", params={"limit": 100})).json()["data"]]
        await wait_uq(bob, bob_job, ("succeeded",))
        for params, loc in (
            ({"cursor": "abc"}, "cursor"),
            ({"cursor": "2147483648"}, "cursor"),
            ({"status": "done"}, "status"),
            ({"limit": 0}, "limit"),
            ({"limit": 101}, "limit"),
        ):
            r = await c.get("/v1/uq", params=params)
            assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", loc], (params, r.text)
    async with api.client(auth=False) as anonymous:
        assert (await anonymous.get("/v1/uq")).status_code == 401


async def test_the_list_is_in_the_openapi_document(api: Api) -> None:
    async with api.client(auth=False) as c:
        doc = (await c.get("/openapi.json")).json()
    op = doc["paths"]["/v1/uq"]["get"]
    assert op["operationId"] == "list_uq"
    assert {p["name"] for p in op["parameters"]} == {"limit", "cursor", "status"}
    assert op["responses"]["200"]["content"]["application/json"]["schema"] == {
        "$ref": "#/components/schemas/UQJobsPublic"
    }
    for path in ("/v1/uq/{job_id}/events", "/v1/studies/{study_id}/events"):
        event = doc["paths"][path]["get"]["responses"]["200"]["content"]["text/event-stream"]["schema"]
        assert event["properties"]["event"]["enum"] == ["progress", "end", "stopping", "revoked"]
