"""The same study on other back ends: a real PostgreSQL server and a real Dask cluster (scheduler + 2 workers)."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

from service import Settings
from tests.support.postgres import postgres_url  # noqa: F401  (session fixture)
from tests.support.servers import dask_cluster, dask_worker
from tests.support.waiting import GUARD_S

from .conftest import SMALL, assert_points_equal_library, running_api, sqlite_url, wait_status

pytestmark = pytest.mark.service

BODY: dict[str, Any] = {
    "params": SMALL,
    "grid": {"mu": [0.28, 0.32], "sigma_mpa": [300.0], "patch_mm": [2.0, 4.0]},
    "samples": 2500,
    "seed": 21,
}


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with dask_cluster(workers=2, log_dir=tmp_path_factory.mktemp("dask")) as address:
        yield address


async def test_postgres_store(postgres_url: str) -> None:  # noqa: F811
    settings = Settings(database_url=postgres_url, runner="inline")
    async with running_api(settings) as api, api.client() as c, api.client(api.other_key) as bob:
        h = {"Idempotency-Key": "pg"}
        r = await c.post("/v1/studies", json=BODY, headers=h)
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        assert (await c.post("/v1/studies", json=BODY, headers=h)).json()["id"] == sid
        assert (await c.post("/v1/studies", json={**BODY, "seed": 1}, headers=h)).status_code == 422
        assert (await bob.get(f"/v1/studies/{sid}")).status_code == 404
        study = await wait_status(c, sid, ("succeeded", "failed"))
        assert study["status"] == "succeeded", study
        assert study["progress"] == {"done": 4 * 2500, "total": 4 * 2500}
        assert_points_equal_library(BODY, (await c.get(f"/v1/studies/{sid}/result")).json())
        assert (await c.get("/readyz")).json()["checks"]["database"] == "ok"


async def test_dask_runner(dask_scheduler: str, tmp_path: Path) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), dask_scheduler=dask_scheduler)
    assert settings.runner_kind() == "dask"
    async with running_api(settings) as api, api.client() as c:
        assert api.app.state.manager.runner.parallelism == 2
        sid = (await c.post("/v1/studies", json=BODY)).json()["id"]
        study = await wait_status(c, sid, ("succeeded", "failed"))
        assert study["status"] == "succeeded", study
        assert_points_equal_library(BODY, (await c.get(f"/v1/studies/{sid}/result")).json())
        assert (await c.get("/readyz")).json()["checks"] == {"database": "ok", "executor": "ok"}
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3})
        assert r.status_code == 200 and r.json()["mu"] == 0.3


async def _until(condition: Callable[[], bool], timeout: float = GUARD_S) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        await asyncio.sleep(0.1)


async def test_dask_chunks_in_flight_follow_workers_joining_and_leaving(dask_scheduler: str, tmp_path: Path) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), dask_scheduler=dask_scheduler)
    async with running_api(settings) as api, api.client() as c:
        manager = api.app.state.manager
        assert (manager.runner.parallelism, manager.chunks_in_flight_limit()) == (2, 4)
        with dask_worker(dask_scheduler):
            await _until(lambda: manager.runner.parallelism == 3)
            assert manager.chunks_in_flight_limit() == 6
            body = {**BODY, "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0, 4.0]}, "samples": 8192}
            sid = (await c.post("/v1/studies", json=body)).json()["id"]
            most = 0
            while (await c.get(f"/v1/studies/{sid}")).json()["status"] in ("queued", "running"):
                most = max(most, manager.chunks_in_flight)
                await asyncio.sleep(0.01)
            assert most == 6  # the third worker's share is in flight, not the 4 sized at start-up
            assert_points_equal_library(body, (await c.get(f"/v1/studies/{sid}/result")).json())
        await _until(lambda: manager.runner.parallelism == 2)
        assert manager.chunks_in_flight_limit() == 4
