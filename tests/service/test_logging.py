"""The server's log: info messages shown, time, level and logger on every line; JSON on request."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from service.db import make_engine, make_sessionmaker, migrate
from service.jobs import store
from tests.support.servers import service_process
from tests.support.waiting import until

from .conftest import SMALL_STUDY
from .test_server import server_env

pytestmark = pytest.mark.service

_TEXT_LINE = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}[+-]\d{4} (DEBUG|INFO|WARNING|ERROR|CRITICAL) [\w.]+: ")


def _queued_study(env: dict[str, str]) -> str:
    """A study left queued in the database (resumed, and logged, when the server starts)."""
    engine = make_engine(env["SQUEAL_DATABASE_URL"])
    migrate(engine)
    sessions = make_sessionmaker(engine)
    key = store.create_key(sessions, "log")[0]
    study, _ = store.create_study(sessions, key.id, SMALL_STUDY, request_hash="h", idempotency_key=None, max_active=10)
    engine.dispose()
    return study.id


@pytest.mark.parametrize("fmt", ["text", "json"])
def test_every_log_line_has_time_level_and_logger(tmp_path: Path, fmt: str) -> None:
    env = {**server_env(tmp_path), "SQUEAL_LOG_LEVEL": "info", "SQUEAL_LOG_FORMAT": fmt}
    sid = _queued_study(env)
    with service_process(env, tmp_path / "server.log") as server:
        until(lambda: f"resuming study {sid}" in server.log_text(), "the resume message")
        until(
            lambda: "Uvicorn running" in server.log_text() or "Application startup complete" in server.log_text(),
            "uvicorn's start-up lines",
        )
    lines = [line for line in server.log_text().splitlines() if line.strip()]
    assert lines
    for line in lines:
        if fmt == "json":
            record = json.loads(line)
            assert set(record) >= {"time", "level", "logger", "message"}, line
            assert re.match(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}[+-]\d{4}$", record["time"]), line
        else:
            assert _TEXT_LINE.match(line), line
    resumed = [line for line in lines if f"resuming study {sid}" in line]
    if fmt == "json":
        assert json.loads(resumed[0])["logger"] == "squeal.service.jobs"
        assert json.loads(resumed[0])["level"] == "INFO"
    else:
        assert " INFO squeal.service.jobs: resuming study" in resumed[0]
