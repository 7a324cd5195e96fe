"""``/v1/uq``: uncertainty propagation as a job (its result is the library's, cancel, limits, restart)."""

from __future__ import annotations

import asyncio
import csv
import io
import json
import time
import zlib
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from service import Settings
from service.db import make_engine, make_sessionmaker
from service.jobs import uq as jobs
from service.uq_models import UQJob
from squeal_model.uq import run_uq
from tests.support.waiting import GUARD_S

from .conftest import SMALL, Api, running_api, sqlite_url, wait_for_status

pytestmark = pytest.mark.service

SPEC: dict[str, Any] = {
    "params": SMALL,
    "inputs": {"mu": {"dist": "uniform", "low": 0.2, "high": 0.4}},
    "field": {"sigma_mpa": 100.0, "patch_mm": 3.0},
}


async def wait_uq(client: httpx.AsyncClient, job_id: str, statuses: tuple[str, ...], timeout: float = GUARD_S) -> Any:
    return await wait_for_status(client, f"/v1/uq/{job_id}", statuses, timeout)


async def test_an_mc_job_equals_run_uq_and_its_csv_holds_every_run(api: Api) -> None:
    body = {"spec": SPEC, "method": "mc", "samples": 120, "seed": 5}
    async with api.client() as c:
        r = await c.post("/v1/uq", json=body)
        assert r.status_code == 202, r.text
        job = r.json()
        assert r.headers["location"] == f"/v1/uq/{job['id']}"
        assert job["model_evaluations"] == 120 and job["progress"]["total"] == 120
        done = await wait_uq(c, job["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        assert done["progress"] == {"done": 120, "total": 120}
        result = (await c.get(f"/v1/uq/{job['id']}/result")).json()
        table = (await c.get(f"/v1/uq/{job['id']}/result.csv")).text
        events = (await c.get(f"/v1/uq/{job['id']}/events")).text
    ref = run_uq(SPEC, method="mc", samples=120, seed=5)
    assert result == json.loads(json.dumps(ref.to_dict()))
    rows = list(csv.reader(io.StringIO(table)))
    assert rows[0] == ["run", "mu", "unstable"]
    assert ref.X is not None and ref.Y is not None
    assert [[float(v) for v in row[1:]] for row in rows[1:]] == [[*x, y] for x, y in zip(ref.X, ref.Y, strict=True)]
    assert events.startswith("event: end") and '"status":"succeeded"' in events


async def test_idempotency_key_returns_the_same_job_and_refuses_another_body(api: Api) -> None:
    body = {"spec": SPEC, "samples": 8, "seed": 1}
    async with api.client() as c:
        a = await c.post("/v1/uq", json=body, headers={"Idempotency-Key": "k1"})
        b = await c.post("/v1/uq", json=body, headers={"Idempotency-Key": "k1"})
        assert a.status_code == b.status_code == 202 and a.json()["id"] == b.json()["id"]
        other = await c.post("/v1/uq", json={**body, "seed": 2}, headers={"Idempotency-Key": "k1"})
        assert other.status_code == 422 and other.json()["detail"][0]["loc"] == ["header", "Idempotency-Key"]
        # the inputs' order is the draws' order: another order is another request
        two = {"mu": SPEC["inputs"]["mu"], "disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01}}
        first = {**body, "spec": {**SPEC, "inputs": two}}
        swapped = {**body, "spec": {**SPEC, "inputs": dict(reversed(two.items()))}}
        assert (await c.post("/v1/uq", json=first, headers={"Idempotency-Key": "k2"})).status_code == 202
        again = await c.post("/v1/uq", json=swapped, headers={"Idempotency-Key": "k2"})
        assert again.status_code == 422, again.text
        await wait_uq(c, a.json()["id"], ("succeeded",))
    async with api.client(api.other_key) as c:
        assert (await c.get(f"/v1/uq/{a.json()['id']}")).status_code == 404


@pytest.mark.parametrize(
    ("change", "loc", "msg"),
    [
        ({"spec": {**SPEC, "inputs": {}}}, ["body", "spec", "inputs"], "give at least one uncertain input"),
        (
            {"spec": {**SPEC, "inputs": {"colour": {"dist": "uniform", "low": 0, "high": 1}}}},
            ["body", "spec", "colour"],
            "unknown uncertain input",
        ),
        ({"spec": {**SPEC, "quantity": "loudness"}}, ["body", "spec", "quantity"], "in the uncertainty description"),
        ({"spec": {**SPEC, "bogus": 1}}, ["body", "spec", "bogus"], "in the uncertainty description"),
        ({"method": "pce"}, ["body", "method"], "pce needs a deterministic model"),
    ],
)
async def test_bad_specs_are_422_with_the_core_message(
    api: Api, change: dict[str, Any], loc: list[str], msg: str
) -> None:
    async with api.client() as c:
        r = await c.post("/v1/uq", json={"spec": SPEC, "samples": 8, **change})
    assert r.status_code == 422, r.text
    err = r.json()["detail"][0]
    assert err["loc"] == loc and msg in err["msg"], err


@pytest.fixture
async def limited(tmp_path: Path) -> AsyncIterator[Api]:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_total_samples=1000)
    async with running_api(settings) as a:
        yield a


async def test_limits_count_the_methods_model_runs_before_any_work(limited: Api) -> None:
    spec = {**SPEC, "inputs": {**SPEC["inputs"], "disc_damping_ratio": {"dist": "uniform", "low": 0.0, "high": 0.01}}}
    async with limited.client() as c:
        ok = await c.post("/v1/uq", json={"spec": spec, "method": "mc", "samples": 200})
        assert ok.status_code == 202, ok.text
        # sobol: N (d + 2) + N (the random field) = 200 x 5 = 1000 runs is at the limit; 201 x 5 is above
        r = await c.post("/v1/uq", json={"spec": spec, "method": "sobol", "samples": 201})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0] == {
            "loc": ["body", "samples"],
            "msg": "sobol with 201 samples makes 1005 model runs; the limit is 1000 (SQUEAL_MAX_TOTAL_SAMPLES)",
            "type": "value_error",
        }
        await wait_uq(c, ok.json()["id"], ("succeeded",))
    engine = make_engine(limited.settings.database_url)
    with make_sessionmaker(engine)() as s:
        assert [j.method for j in s.query(UQJob).all()] == ["mc"]  # the refused job was never stored
    engine.dispose()


async def test_cancel_stops_a_running_job(api: Api) -> None:
    async with api.client() as c:
        big = (await c.post("/v1/uq", json={"spec": SPEC, "samples": 2_000_000, "seed": 1})).json()
        deadline = time.monotonic() + GUARD_S
        while (status := (await c.get(f"/v1/uq/{big['id']}")).json())["progress"]["done"] == 0:
            assert time.monotonic() < deadline, status
            await asyncio.sleep(0.05)
        r = await c.delete(f"/v1/uq/{big['id']}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled", r.text
        assert (await c.get(f"/v1/uq/{big['id']}/result")).status_code == 409
        assert (await c.delete(f"/v1/uq/{big['id']}")).status_code == 200  # cancelling again: still cancelled
        # the inline runner has one thread: a small job finishes only once the big one has stopped
        small = (await c.post("/v1/uq", json={"spec": SPEC, "samples": 8})).json()
        assert (await wait_uq(c, small["id"], ("succeeded", "failed")))["status"] == "succeeded"
        assert (await c.get(f"/v1/uq/{big['id']}")).json()["status"] == "cancelled"


async def test_a_job_found_unfinished_at_start_runs_again(tmp_path: Path) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline")
    async with running_api(settings) as a, a.client() as c:  # creates the schema and the keys
        first = (await c.post("/v1/uq", json={"spec": SPEC, "samples": 16, "seed": 9})).json()
        await wait_uq(c, first["id"], ("succeeded",))
    # a job the previous process had stored (queued) or begun (running) when it died
    engine = make_engine(settings.database_url)
    sessions = make_sessionmaker(engine)
    req = jobs.UQRequest(spec=SPEC, method="mc", samples=16, seed=9, evaluations=16)
    queued, _ = jobs.create_job(sessions, 1, req, request_hash="x", idempotency_key=None, max_active=5)
    running, _ = jobs.create_job(sessions, 1, req, request_hash="y", idempotency_key=None, max_active=5)
    with sessions.begin() as s:
        s.get(UQJob, running.seq).status = "running"  # type: ignore[union-attr]
    engine.dispose()
    app_settings = Settings(database_url=settings.database_url, runner="inline")
    async with running_api(app_settings) as b, b.client(a.key) as c:
        for job in (queued, running):
            assert (await wait_uq(c, job.id, ("succeeded", "failed")))["status"] == "succeeded"
            assert (await c.get(f"/v1/uq/{job.id}/result")).json() == (
                await c.get(f"/v1/uq/{first['id']}/result")
            ).json()


async def test_the_runs_are_stored_and_served_in_blocks(api: Api, monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 23, item 1: a job's runs are blocks of rows (the JSON result holds none); the CSV streams them back."""
    monkeypatch.setattr(jobs, "RUN_BLOCK_ROWS", 50)  # 120 runs: three blocks, the last one short
    body = {"spec": SPEC, "method": "mc", "samples": 120, "seed": 5}
    async with api.client() as c:
        job = (await c.post("/v1/uq", json=body)).json()
        assert (await wait_uq(c, job["id"], ("succeeded", "failed")))["status"] == "succeeded"
        result = (await c.get(f"/v1/uq/{job['id']}/result")).json()
        table = (await c.get(f"/v1/uq/{job['id']}/result.csv")).text
    sessions = api.app.state.sessions
    assert jobs.get_job(sessions, job["id"]).run_blocks == 3  # type: ignore[union-attr]
    assert [len(zlib.decompress(b).splitlines()) for b in jobs.read_runs(sessions, job["id"], 0, 10)] == [51, 50, 20]
    assert "csv" not in result and "X" not in result
    ref = run_uq(SPEC, method="mc", samples=120, seed=5)
    assert ref.X is not None and ref.Y is not None
    rows = list(csv.reader(io.StringIO(table)))
    assert rows[0] == ["run", "mu", "unstable"] and [int(r[0]) for r in rows[1:]] == list(range(120))
    assert [[float(v) for v in row[1:]] for row in rows[1:]] == [[*x, y] for x, y in zip(ref.X, ref.Y, strict=True)]


def test_a_task_without_a_runs_file_returns_its_blocks() -> None:
    """On a runner elsewhere (Dask) the blocks come back with the task's answer; the same CSV as through a file."""
    head, blocks = jobs.uq_task(SPEC, "mc", 40, 3)
    assert blocks is not None and json.loads(head)["run_blocks"] == len(blocks) == 1
    assert "csv" not in json.loads(head)
    text = zlib.decompress(blocks[0]).decode()
    assert text.startswith("run,mu,unstable\n") and len(text.splitlines()) == 41


def test_the_migration_splits_an_old_jobs_csv_into_blocks(tmp_path: Path) -> None:
    """A job stored before the blocks (its CSV one text value) keeps its runs after the upgrade."""
    from alembic import command
    from alembic.config import Config
    from sqlalchemy import text

    import service.db

    url = sqlite_url(tmp_path)
    engine = make_engine(url)
    config = Config(str(Path(service.db.__file__).parent / "alembic.ini"))
    config.set_main_option("script_location", str(Path(service.db.__file__).parent / "migrations"))
    old_csv = "run,mu,unstable\n" + "".join(f"{i},0.{i:05d},1.0\n" for i in range(45_000))
    with engine.begin() as connection:
        config.attributes["connection"] = connection
        command.upgrade(config, "0004")
        connection.execute(
            text("INSERT INTO api_keys (name, prefix, key_hash, created_at) VALUES ('a', 'p', 'h', '2026-12-18')")
        )
        connection.execute(
            text(
                "INSERT INTO uq_jobs (id, key_id, status, method, samples, seed, spec, evaluations, done_evaluations,"
                " request_hash, result, samples_csv, created_at) VALUES ('old', 1, 'succeeded', 'mc', 45000, 1, '{}',"
                " 45000, 45000, 'h', '{}', :csv, '2026-12-18'), ('sub', 1, 'succeeded', 'subset', 8, 1, '{}', 8, 8,"
                " 'h', '{}', NULL, '2026-12-18')"
            ),
            {"csv": old_csv},
        )
    service.db.migrate(engine)
    sessions = make_sessionmaker(engine)
    old = jobs.get_job(sessions, "old")
    assert old is not None and old.run_blocks == 3 and jobs.get_job(sessions, "sub").run_blocks is None  # type: ignore[union-attr]
    assert b"".join(zlib.decompress(b) for b in jobs.read_runs(sessions, "old", 0, 3)).decode() == old_csv
    with engine.begin() as connection:
        config.attributes["connection"] = connection
        command.downgrade(config, "0004")
        assert connection.execute(text("SELECT samples_csv FROM uq_jobs WHERE id = 'old'")).scalar_one() == old_csv


async def test_a_job_whose_runs_cannot_be_read_back_fails_and_keeps_no_blocks(
    api: Api, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A runs file cut short (a full disk): the job fails saying so, and the blocks stored before are dropped."""
    monkeypatch.setattr(jobs, "RUN_BLOCK_ROWS", 10)  # 120 runs: 12 blocks, 8 stored before the cut one is read
    write = jobs.write_blocks

    def cut(path: str, blocks: Any) -> int:
        count = write(path, blocks)
        with open(path, "r+b") as f:
            f.truncate(Path(path).stat().st_size - 5)
        return count

    monkeypatch.setattr(jobs, "write_blocks", cut)
    async with api.client() as c:
        job = (await c.post("/v1/uq", json={"spec": SPEC, "method": "mc", "samples": 120, "seed": 5})).json()
        done = await wait_uq(c, job["id"], ("succeeded", "failed"))
        assert done["status"] == "failed" and "truncated" in done["error"], done
        assert (await c.get(f"/v1/uq/{job['id']}/result.csv")).status_code == 409
    assert jobs.read_runs(api.app.state.sessions, job["id"], 0, 100) == []
