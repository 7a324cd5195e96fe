"""``/v1/uq`` jobs beside the studies: the list, ``/metrics``, and the process pool (progress, cancel).

Waits are on states (:mod:`tests.support.waiting`); their guard only turns a hang into a failure.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import httpx
import pytest

from service import Settings
from service.cli import main
from service.jobs import store
from service.jobs import uq as uq_jobs
from tests.support.waiting import until_async

from .conftest import Api, running_api, sqlite_url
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
        # the data of `revoked` is {"id", "detail"}, of the others the job's status
        by_event = {
            tuple(b["properties"]["event"].get("enum", [b["properties"]["event"].get("const")])): b["properties"][
                "data"
            ]
            for b in event["oneOf"]
        }
        job = "UQJobPublic" if "uq" in path else "StudyPublic"
        assert by_event[("progress", "end", "stopping")]["contentSchema"] == {"$ref": f"#/components/schemas/{job}"}
        revoked = by_event[("revoked",)]["contentSchema"]
        assert revoked["required"] == ["id", "detail"] and set(revoked["properties"]) == {"id", "detail"}


async def test_metrics_count_uq_jobs_by_status(api: Api) -> None:
    async with api.client() as c:
        job = (await c.post("/v1/uq", json=_body(1))).json()["id"]
        await wait_uq(c, job, ("succeeded",))
        text = (await c.get("/metrics")).text
    assert 'squeal_uq_jobs{status="succeeded"} 1.0' in text
    assert 'squeal_uq_jobs{status="running"} 0.0' in text
    assert 'squeal_jobs{status="succeeded"} 0.0' in text  # studies are counted apart


async def _progressing(c: httpx.AsyncClient, job_id: str) -> None:
    async def moved() -> bool:
        status = (await c.get(f"/v1/uq/{job_id}")).json()
        assert status["status"] in ("queued", "running"), status
        return bool(status["status"] == "running" and status["progress"]["done"] > 0)

    await until_async(moved, f"uncertainty job {job_id} reporting progress")


async def test_a_job_in_the_process_pool_reports_progress_and_is_stopped_mid_run(tmp_path: Path) -> None:
    """One worker. A long job reports its progress while it runs; ``DELETE`` kills its worker at once;
    a second long job cancelled by ``squeal-service studies cancel --key`` (another process, the
    database only) is stopped too; then a small job runs on the new worker."""
    settings = Settings(database_url=sqlite_url(tmp_path), runner="process", workers=1, max_running_per_key=10)
    long_job = {"spec": SPEC, "method": "mc", "samples": 2_000_000, "seed": 1}
    async with running_api(settings) as api, api.client() as c:
        pool = api.app.state.uq.runner.pool
        for how in ("DELETE", "studies cancel --key"):
            (worker,) = pool.pids
            job = (await c.post("/v1/uq", json=long_job)).json()["id"]
            await _progressing(c, job)
            assert pool.running == 1
            if how == "DELETE":
                r = await c.delete(f"/v1/uq/{job}")
                assert r.status_code == 200 and r.json()["status"] == "cancelled", r.text
            else:
                key = store.find_key(api.app.state.sessions, api.key)
                assert key is not None
                assert main(["studies", "cancel", "--key", str(key.id), "--database-url", settings.database_url]) == 0

            async def replaced(worker: int = worker) -> bool:
                return worker not in pool.pids and pool.running == 0

            await until_async(replaced, f"the worker of job {job} ({how}) killed and replaced")
            status = (await c.get(f"/v1/uq/{job}")).json()
            assert status["status"] == "cancelled" and status["progress"]["done"] < 2_000_000, status
        small = (await c.post("/v1/uq", json=_body(3))).json()["id"]
        assert (await wait_uq(c, small, ("succeeded", "failed")))["status"] == "succeeded"
        assert [j["status"] for j in (await c.get("/v1/uq")).json()["data"]] == ["succeeded", "cancelled", "cancelled"]


async def test_a_database_hiccup_while_a_job_runs_does_not_fail_it(api: Api, monkeypatch: pytest.MonkeyPatch) -> None:
    """The driver reads the job's row at every poll; an error of the database there is not the job's."""
    from sqlalchemy.exc import OperationalError

    real = uq_jobs._progress
    failed = threading.Event()

    def flaky(sessions: store.Sessions, job_id: str, done: int | None) -> bool:
        if not failed.is_set():
            failed.set()
            raise OperationalError("SELECT", {}, Exception("database is away"))
        return real(sessions, job_id, done)

    monkeypatch.setattr(uq_jobs, "_progress", flaky)
    release = threading.Event()
    blocker = api.app.state.uq.runner.submit(release.wait)  # the inline runner's one thread: the job waits
    try:
        async with api.client() as c:
            job = (await c.post("/v1/uq", json=_body(4))).json()["id"]

            async def polled() -> bool:
                return failed.is_set()

            await until_async(polled, "the driver's first poll (which fails)")
            release.set()
            assert (await wait_uq(c, job, ("succeeded", "failed")))["status"] == "succeeded"
    finally:
        release.set()
        blocker.result()
