"""Fixtures of the service tests: an app on the ASGI transport with two API keys."""

from __future__ import annotations

import contextlib
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from service import Settings, create_app
from service.db import make_engine, make_sessionmaker, migrate
from service.jobs.store import StudySpec, create_key
from squeal_model import ModelParams, StudyPoint, make_params, run_study
from tests.support.waiting import GUARD_S

SMALL = {"nx": 30, "nz": 20}
#: One grid point of the small model in one chunk of 1024 samples: a study for tests that store one directly.
SMALL_STUDY = StudySpec(
    preset="paper",
    params=SMALL,
    grid={"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]},
    samples=1024,
    seed=1,
    tolerance=1e-9,
    chunk_samples=1024,
)


@dataclass
class Api:
    """A running app and two keys."""

    app: FastAPI
    key: str
    other_key: str
    settings: Settings

    def client(self, key: str | None = None, *, auth: bool = True) -> httpx.AsyncClient:
        headers = {"Authorization": f"Bearer {key or self.key}"} if auth else {}
        return httpx.AsyncClient(transport=httpx.ASGITransport(app=self.app), base_url="http://test", headers=headers)


def make_keys(url: str) -> tuple[str, str]:
    engine = make_engine(url)
    migrate(engine)
    sessions = make_sessionmaker(engine)
    keys = create_key(sessions, "alice")[1], create_key(sessions, "bob")[1]
    engine.dispose()
    return keys


@contextlib.asynccontextmanager
async def running_api(settings: Settings) -> AsyncIterator[Api]:
    key, other = make_keys(settings.database_url)
    app = create_app(settings)
    async with app.router.lifespan_context(app):
        yield Api(app=app, key=key, other_key=other, settings=settings)


def sqlite_url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'service.db'}"


@pytest.fixture
async def api(tmp_path: Path) -> AsyncIterator[Api]:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_running_per_key=50)
    async with running_api(settings) as a:
        yield a


def reference_point(params: ModelParams, mu: float, sigma_mpa: float, patch_mm: float, n: int, seed: int) -> Any:
    """What ``squeal study --json`` prints for one point (the same float conversions as the CLI)."""
    point = StudyPoint(mu=mu, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=n, seed=seed)
    return run_study(params, point).to_dict()


def assert_points_equal_library(body: dict[str, Any], result: dict[str, Any]) -> None:
    """Every point of a result equals ``run_study(...).to_dict()`` exactly."""
    params = make_params(body.get("preset", "paper"), body.get("params", {}))
    grid = body["grid"]
    expected = [(m, s, p) for m in grid["mu"] for s in grid["sigma_mpa"] for p in grid["patch_mm"]]
    assert [(p["mu"], p["sigma_mpa"], p["patch_mm"]) for p in result["points"]] == expected
    for point in result["points"]:
        coords = {k: point[k] for k in ("mu", "sigma_mpa", "patch_mm")}
        # a patch grid's rows name their field kind too (spec section 11: correlated grids)
        assert (point["correlation_mm"], point["kernel"], point["marginal"]) == (None, None, "truncnormal")
        got = {k: v for k, v in point.items() if k not in (*coords, "correlation_mm", "kernel", "marginal")}
        want = reference_point(params, **coords, n=body["samples"], seed=body["seed"])
        assert got == want, (coords, _differences(got, want))


def _differences(got: Any, want: Any, path: str = "") -> list[str]:
    if isinstance(got, dict) and isinstance(want, dict):
        return [d for k in sorted(set(got) | set(want)) for d in _differences(got.get(k), want.get(k), f"{path}.{k}")]
    if isinstance(got, list) and isinstance(want, list) and len(got) == len(want):
        return [d for i, (g, w) in enumerate(zip(got, want, strict=True)) for d in _differences(g, w, f"{path}[{i}]")]
    return [] if got == want else [f"{path}: {got!r} != {want!r}"]


async def wait_status(
    client: httpx.AsyncClient, study_id: str, statuses: tuple[str, ...], timeout: float = GUARD_S
) -> Any:
    """Poll a study until its status is one of ``statuses``; its status JSON."""
    return await wait_for_status(client, f"/v1/studies/{study_id}", statuses, timeout)


async def wait_for_status(client: httpx.AsyncClient, url: str, statuses: tuple[str, ...], timeout: float) -> Any:
    """Poll the job at ``url`` (a study, an uncertainty job) until its status is one of ``statuses``."""
    import asyncio
    import time

    deadline = time.monotonic() + timeout
    while True:
        r = await client.get(url)
        assert r.status_code == 200, r.text
        if r.json()["status"] in statuses:
            return r.json()
        assert time.monotonic() < deadline, r.json()
        await asyncio.sleep(0.05)
