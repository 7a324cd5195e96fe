"""Uncertainty jobs' runs in blocks on the other back ends: PostgreSQL (with migration 0005 both ways) and Dask."""

from __future__ import annotations

import zlib
from collections.abc import Iterator
from pathlib import Path

import pytest
from alembic import command
from alembic.config import Config

import service.db
from service import Settings
from service.db import make_engine, make_sessionmaker
from service.jobs import uq as jobs
from tests.support.postgres import postgres_url  # noqa: F401  (session fixture)
from tests.support.servers import dask_cluster

from .conftest import running_api, sqlite_url
from .test_uq_api import SPEC, wait_uq

pytestmark = pytest.mark.service

BODY = {"spec": SPEC, "method": "mc", "samples": 120, "seed": 5}


def _migrate_to(url: str, revision: str, *, down: bool) -> None:
    config = Config(str(Path(service.db.__file__).parent / "alembic.ini"))
    config.set_main_option("script_location", str(Path(service.db.__file__).parent / "migrations"))
    engine = make_engine(url)
    with engine.begin() as connection:
        config.attributes["connection"] = connection
        (command.downgrade if down else command.upgrade)(config, revision)
    engine.dispose()


async def test_runs_in_blocks_on_postgres_and_migration_0005_both_ways(
    postgres_url: str,  # noqa: F811
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(jobs, "RUN_BLOCK_ROWS", 50)
    settings = Settings(database_url=postgres_url, runner="inline")
    async with running_api(settings) as api, api.client() as c:
        job = (await c.post("/v1/uq", json=BODY)).json()["id"]
        assert (await wait_uq(c, job, ("succeeded", "failed")))["status"] == "succeeded"
        table = (await c.get(f"/v1/uq/{job}/result.csv")).text
        assert jobs.get_job(api.app.state.sessions, job).run_blocks == 3  # type: ignore[union-attr]
    assert len(table.splitlines()) == 121 and table.startswith("run,mu,unstable\n")
    _migrate_to(postgres_url, "0004", down=True)  # the blocks back into one CSV value ...
    _migrate_to(postgres_url, "head", down=False)  # ... and split again (20 000 rows a block: one)
    engine = make_engine(postgres_url)
    sessions = make_sessionmaker(engine)
    assert jobs.get_job(sessions, job).run_blocks == 1  # type: ignore[union-attr]
    assert zlib.decompress(jobs.read_runs(sessions, job, 0, 10)[0]).decode() == table
    engine.dispose()


@pytest.fixture(scope="module")
def dask_scheduler(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with dask_cluster(workers=1, log_dir=tmp_path_factory.mktemp("dask")) as address:
        yield address


async def test_runs_come_back_from_dask_in_blocks(dask_scheduler: str, tmp_path: Path) -> None:
    """A Dask task cannot write to the service's files: it returns its blocks; the CSV is the same."""
    settings = Settings(database_url=sqlite_url(tmp_path), dask_scheduler=dask_scheduler)
    async with running_api(settings) as api, api.client() as c:
        assert not api.app.state.uq.runner.same_host
        job = (await c.post("/v1/uq", json=BODY)).json()["id"]
        assert (await wait_uq(c, job, ("succeeded", "failed")))["status"] == "succeeded"
        table = (await c.get(f"/v1/uq/{job}/result.csv")).text
    local = Settings(database_url=sqlite_url(tmp_path / "local"), runner="inline")
    (tmp_path / "local").mkdir()
    async with running_api(local) as api, api.client() as c:
        ref = (await c.post("/v1/uq", json=BODY)).json()["id"]
        assert (await wait_uq(c, ref, ("succeeded", "failed")))["status"] == "succeeded"
        assert (await c.get(f"/v1/uq/{ref}/result.csv")).text == table
