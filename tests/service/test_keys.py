"""API keys: revocation, deletion, authentication before the body is read, the atomic running-study limit."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import delete

from service import Settings
from service.cli import main as service_cli
from service.db import make_engine, make_sessionmaker
from service.jobs import store
from service.models import ApiKey
from tests.support.postgres import postgres_url  # noqa: F401  (session fixture)

from .conftest import SMALL, Api, running_api, sqlite_url

pytestmark = pytest.mark.service

TINY: dict[str, Any] = {
    "params": SMALL,
    "grid": {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]},
    "samples": 2,
    "seed": 0,
}


def _key_id(url: str, name: str) -> int:
    engine = make_engine(url)
    try:
        return next(k.id for k in store.list_keys(make_sessionmaker(engine)) if k.name == name)
    finally:
        engine.dispose()


async def _until_401(client: httpx.AsyncClient, within_s: float) -> float:
    start = time.monotonic()
    while True:
        r = await client.get("/v1/studies")
        if r.status_code == 401:
            assert r.json() == {"detail": "unknown API key"}
            return time.monotonic() - start
        assert r.status_code == 200, r.text
        assert time.monotonic() - start < within_s, "the key still works"
        await asyncio.sleep(0.1)


async def test_revoked_key_is_refused_within_5_s_and_listed_as_revoked(
    api: Api, capsys: pytest.CaptureFixture[str]
) -> None:
    url = api.settings.database_url
    async with api.client() as c, api.client(api.other_key) as bob:
        assert (await c.get("/v1/studies")).status_code == 200  # now cached
        kid = _key_id(url, "alice")
        assert service_cli(["keys", "revoke", str(kid), "--database-url", url]) == 0
        assert f"revoked API key {kid}" in capsys.readouterr().out
        assert await _until_401(c, within_s=5.0) <= 5.0
        r = await c.post("/v1/studies", json=TINY)
        assert r.status_code == 401, r.text
        assert (await bob.get("/v1/studies")).status_code == 200
    assert service_cli(["keys", "list", "--database-url", url]) == 0
    lines = {line.split("\t")[1]: line for line in capsys.readouterr().out.splitlines()}
    assert "revoked" in lines["alice"] and "revoked" not in lines["bob"]


def test_revoke_unknown_key_is_a_one_line_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    url = sqlite_url(tmp_path)
    assert service_cli(["keys", "revoke", "42", "--database-url", url]) == 2
    assert capsys.readouterr().err == "squeal-service: error: no API key with id 42 (see `keys list`)\n"
    assert service_cli(["keys", "revoke", "x", "--database-url", url]) == 2


async def test_deleted_key_is_401_not_500(api: Api) -> None:
    async with api.client() as c:
        assert (await c.get("/v1/studies")).status_code == 200
        engine = make_engine(api.settings.database_url)
        with engine.begin() as conn:
            conn.execute(delete(ApiKey).where(ApiKey.name == "alice"))
        engine.dispose()
        await _until_401(c, within_s=5.0)
        r = await c.post("/v1/studies", json=TINY)
        assert r.status_code == 401, r.text


async def test_unauthenticated_bodies_are_not_read(api: Api) -> None:
    received = 0

    async def body() -> Any:
        nonlocal received
        for _ in range(64):
            received += 1
            yield b" " * 65536

    async with api.client(auth=False) as c:
        r = await c.post("/v1/studies", content=body(), headers={"Content-Type": "application/json"})
        assert r.status_code == 401, r.text
        assert received <= 2  # at most what the transport had buffered before the answer
    async with api.client("sq_not-a-key") as c:
        received = 0
        r = await c.post("/v1/analyses", content=body(), headers={"Content-Type": "application/json"})
        assert r.status_code == 401, r.text
        assert received <= 2


async def test_malformed_json_without_a_key_is_401(api: Api) -> None:
    async with api.client(auth=False) as c:
        for path in ("/v1/studies", "/v1/analyses", "/v1/sweeps"):
            r = await c.post(path, content=b"{not json", headers={"Content-Type": "application/json"})
            assert r.status_code == 401, (path, r.text)
    async with api.client() as c:
        r = await c.post("/v1/studies", content=b"{not json", headers={"Content-Type": "application/json"})
        assert r.status_code == 422, r.text


async def _limit_race(settings: Settings, clients: int) -> None:
    async with running_api(settings) as api:
        barrier = asyncio.Barrier(clients)
        body = {**TINY, "samples": 20000}

        async def submit(i: int) -> int:
            async with api.client() as c:
                await barrier.wait()
                return (await c.post("/v1/studies", json={**body, "seed": i})).status_code

        codes = await asyncio.gather(*(submit(i) for i in range(clients)))
        assert sorted(set(codes)) == [202, 429], codes
        assert codes.count(202) == settings.max_running_per_key, codes
        async with api.client() as c:
            for s in (await c.get("/v1/studies", params={"limit": 100})).json()["data"]:
                await c.delete(f"/v1/studies/{s['id']}")


async def test_running_limit_is_atomic_on_sqlite(tmp_path: Path) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_running_per_key=4)
    await _limit_race(settings, 40)


async def test_running_limit_is_atomic_on_postgres(postgres_url: str) -> None:  # noqa: F811
    settings = Settings(database_url=postgres_url, runner="inline", max_running_per_key=4)
    await _limit_race(settings, 40)
