"""Admin commands of ``squeal-service``: ``prune`` (retention) and ``studies cancel --key``.

Both cover the uncertainty jobs (``/v1/uq``) as well as the studies.
"""

from __future__ import annotations

import zlib
from datetime import timedelta
from pathlib import Path

import pytest
from sqlalchemy import func, select, update

from service.cli import main
from service.db import make_engine, make_sessionmaker, migrate
from service.jobs import store
from service.jobs import uq as uq_jobs
from service.models import PointResult, SampleChunk, Study, utcnow
from service.uq_models import UQJob, UQRunBlock

from .conftest import SMALL, SMALL_STUDY

pytestmark = pytest.mark.service


def _db(tmp_path: Path) -> tuple[str, store.Sessions, int, int]:
    url = f"sqlite:///{tmp_path / 'admin.db'}"
    engine = make_engine(url)
    migrate(engine)
    sessions = make_sessionmaker(engine)
    a = store.create_key(sessions, "a")[0].id
    b = store.create_key(sessions, "b")[0].id
    return url, sessions, a, b


def _study(sessions: store.Sessions, key_id: int, status: str, age_days: float) -> str:
    study, _ = store.create_study(sessions, key_id, SMALL_STUDY, request_hash="h", idempotency_key=None, max_active=100)
    when = utcnow() - timedelta(days=age_days)
    with sessions.begin() as s:
        s.execute(update(Study).where(Study.id == study.id).values(status=status, finished_at=when))
        if status != "succeeded":
            s.add(SampleChunk(study_id=study.id, point_index=0, start=0, stop=1024, data=b"x"))
        else:
            s.add(PointResult(study_id=study.id, index=0, mu=0.3, sigma_mpa=300.0, patch_mm=2.0, result={}))
    return study.id


def _uq_job(sessions: store.Sessions, key_id: int, status: str, age_days: float) -> str:
    spec = {"params": SMALL, "inputs": {"mu": {"dist": "uniform", "low": 0.2, "high": 0.4}}}
    req = uq_jobs.UQRequest(spec=spec, method="mc", samples=8, seed=1, evaluations=8)
    job, _ = uq_jobs.create_job(sessions, key_id, req, request_hash="h", idempotency_key=None, max_active=100)
    when = utcnow() - timedelta(days=age_days)
    values: dict[str, object] = {"status": status, "finished_at": when}
    if status == "succeeded":
        values |= {"result": {"probability": 0.5}, "run_blocks": 1}
    with sessions.begin() as s:
        s.execute(update(UQJob).where(UQJob.id == job.id).values(**values))
        if status == "succeeded":
            s.add(UQRunBlock(job_id=job.id, block=0, data=zlib.compress(b"run,mu,unstable\n")))
    return job.id


def _uq_status(sessions: store.Sessions) -> dict[str, str]:
    with sessions() as s:
        return {i: st for i, st in s.execute(select(UQJob.id, UQJob.status)).all()}


def _ids(sessions: store.Sessions) -> set[str]:
    with sessions() as s:
        return set(s.scalars(select(Study.id)))


def _rows(sessions: store.Sessions, table: type) -> int:
    with sessions() as s:
        return int(s.scalar(select(func.count()).select_from(table)) or 0)


def test_prune_deletes_old_finished_studies_of_the_statuses_asked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url, sessions, a, _ = _db(tmp_path)
    old_cancelled = _study(sessions, a, "cancelled", 40)
    old_failed = _study(sessions, a, "failed", 40)
    old_ok = _study(sessions, a, "succeeded", 40)
    new_cancelled = _study(sessions, a, "cancelled", 1)
    running = _study(sessions, a, "running", 40)
    assert main(["prune", "--older-than", "30", "--status", "cancelled,failed", "--database-url", url]) == 0
    assert "deleted 2 studies" in capsys.readouterr().out
    assert _ids(sessions) == {old_ok, new_cancelled, running}
    assert _rows(sessions, SampleChunk) == 2  # the new cancelled one's and the running one's
    assert main(["prune", "--older-than", "30", "--database-url", url]) == 0  # every finished status
    assert _ids(sessions) == {new_cancelled, running} and _rows(sessions, PointResult) == 0
    assert {old_cancelled, old_failed}.isdisjoint(_ids(sessions))


def test_prune_deletes_old_finished_uq_jobs_with_their_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url, sessions, a, b = _db(tmp_path)
    old_cancelled = _uq_job(sessions, a, "cancelled", 40)
    old_failed = _uq_job(sessions, b, "failed", 40)
    old_ok = _uq_job(sessions, a, "succeeded", 40)
    new_failed = _uq_job(sessions, a, "failed", 1)
    running = _uq_job(sessions, a, "running", 40)
    study = _study(sessions, a, "cancelled", 40)
    assert main(["prune", "--older-than", "30", "--status", "cancelled,failed", "--database-url", url]) == 0
    assert "deleted 1 studies and 2 uncertainty jobs" in capsys.readouterr().out
    assert set(_uq_status(sessions)) == {old_ok, new_failed, running}
    assert main(["prune", "--older-than", "30", "--database-url", url]) == 0  # every finished status
    assert "deleted 0 studies and 1 uncertainty jobs" in capsys.readouterr().out
    assert _uq_status(sessions) == {new_failed: "failed", running: "running"}  # the result went with its row
    assert _rows(sessions, UQRunBlock) == 0  # and its runs
    assert {old_cancelled, old_failed, study}.isdisjoint(_uq_status(sessions).keys() | _ids(sessions))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--older-than", "0"], "days must be > 0"),
        (["--older-than", "nan"], "days must be > 0"),
        (["--older-than", "ten"], "not a number"),
        (["--older-than", "3", "--status", "running"], "queued and running studies are kept"),
    ],
)
def test_prune_rejects_bad_arguments(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    url, *_ = _db(tmp_path)
    assert main(["prune", *args, "--database-url", url]) == 2
    assert message in capsys.readouterr().err


def test_studies_cancel_by_key_cancels_only_that_keys_active_studies(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    url, sessions, a, b = _db(tmp_path)
    mine = [_study(sessions, a, "running", 0), _study(sessions, a, "queued", 0)]
    done = _study(sessions, a, "succeeded", 0)
    other = _study(sessions, b, "running", 0)
    my_jobs = [_uq_job(sessions, a, "running", 0), _uq_job(sessions, a, "queued", 0)]
    done_job = _uq_job(sessions, a, "succeeded", 0)
    other_job = _uq_job(sessions, b, "queued", 0)
    assert main(["studies", "cancel", "--key", str(a), "--database-url", url]) == 0
    assert "cancelled 2 studies and 2 uncertainty jobs of key" in capsys.readouterr().out
    jobs = _uq_status(sessions)
    assert [jobs[i] for i in my_jobs] == ["cancelled", "cancelled"]
    assert (jobs[done_job], jobs[other_job]) == ("succeeded", "queued")
    with sessions() as s:
        status = {i: st for i, st in s.execute(select(Study.id, Study.status)).all()}
    assert [status[i] for i in mine] == ["cancelled", "cancelled"]
    assert (status[done], status[other]) == ("succeeded", "running")
    assert main(["studies", "cancel", "--key", "x", "--database-url", url]) == 2
