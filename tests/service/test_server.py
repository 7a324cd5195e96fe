"""End to end against real ``squeal-service serve`` processes (uvicorn, process pool): SSE and ``kill -9``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from sqlalchemy import select

from service.db import make_engine, make_sessionmaker
from service.models import PointResult
from tests.support.servers import create_key, service_process
from tests.support.waiting import GUARD_S

from .conftest import SMALL, assert_points_equal_library

pytestmark = pytest.mark.service


def server_env(tmp_path: Path) -> dict[str, str]:
    return {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp_path / 'service.db'}",
        "SQUEAL_RUNNER": "process",
        "SQUEAL_WORKERS": "2",
        "SQUEAL_LOG_LEVEL": "warning",
    }


def wait_for(client: httpx.Client, sid: str, ok: Any, timeout: float = GUARD_S) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        study = client.get(f"/v1/studies/{sid}").json()
        if ok(study):
            return study
        assert study["status"] in ("queued", "running"), study
        assert time.monotonic() < deadline, study
        time.sleep(0.02)


def test_submit_follow_events_fetch_result(tmp_path: Path) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [200.0, 400.0], "patch_mm": [2.0]},
        "samples": 3000,
        "seed": 5,
    }
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as c,
    ):
        r = c.post("/v1/studies", json=body)
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        events: list[tuple[str, dict[str, Any]]] = []
        with c.stream("GET", f"/v1/studies/{sid}/events") as stream:
            assert stream.headers["content-type"].startswith("text/event-stream")
            name = None
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    name = line[len("event: ") :]
                elif line.startswith("data: ") and name:
                    events.append((name, json.loads(line[len("data: ") :])))
        assert events[-1][0] == "end" and events[-1][1]["status"] == "succeeded"
        done = [e[1]["progress"]["done"] for e in events]
        assert done == sorted(done) and done[-1] == 6000
        assert_points_equal_library(body, c.get(f"/v1/studies/{sid}/result").json())
        assert c.get("/readyz").json()["checks"] == {"database": "ok", "executor": "ok"}


def finished_points(url: str, sid: str) -> dict[int, Any]:
    engine = make_engine(url)
    with make_sessionmaker(engine)() as s:
        rows = {
            p.index: (p.finished_at, p.result)
            for p in s.scalars(select(PointResult).where(PointResult.study_id == sid))
        }
    engine.dispose()
    return rows


def test_study_survives_kill_9_and_resumes_without_recomputing(tmp_path: Path) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [150.0, 300.0], "patch_mm": [2.0, 4.0, 6.0]},
        "samples": 8192,
        "seed": 3,
    }
    headers = {"Authorization": f"Bearer {key}"}
    with (
        service_process(env, tmp_path / "server1.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=30) as c,
    ):
        sid = c.post("/v1/studies", json=body).json()["id"]
        before = wait_for(c, sid, lambda s: s["points"]["done"] >= 1)
        server.kill()
    assert before["status"] == "running" and before["points"]["done"] < 6, "the study must be killed mid-run"
    kept = finished_points(env["SQUEAL_DATABASE_URL"], sid)
    assert len(kept) >= before["points"]["done"]

    with (
        service_process(env, tmp_path / "server2.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=30) as c,
    ):
        resumed = c.get(f"/v1/studies/{sid}").json()
        assert resumed["progress"]["done"] >= before["progress"]["done"], "progress reported as done was lost"
        final = wait_for(c, sid, lambda s: s["status"] == "succeeded")
        assert final["progress"] == {"done": 6 * 8192, "total": 6 * 8192}
        result = c.get(f"/v1/studies/{sid}/result").json()
    after = finished_points(env["SQUEAL_DATABASE_URL"], sid)
    for index, row in kept.items():
        assert after[index] == row, f"grid point {index} was recomputed after the restart"
    assert_points_equal_library(body, result)
