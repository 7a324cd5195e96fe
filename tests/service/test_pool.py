"""The service's worker pool (:mod:`service.jobs.pool`): fair, bounded, stoppable, a death costs one task.

Each test waits on states (a task running, a file written, a process gone), never on the clock.
"""

from __future__ import annotations

import concurrent.futures
import operator
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from service.jobs.pool import TaskStoppedError, WorkerDiedError, WorkerMemoryError
from service.jobs.runners import ProcessRunner
from tests.support.waiting import until

pytestmark = pytest.mark.service


@pytest.fixture
def runner() -> Iterator[ProcessRunner]:
    r = ProcessRunner(2, retries=1, memory_limit_mb=2048)
    try:
        yield r
    finally:
        r.close()


def _mark_and_sleep(path: str, seconds: float) -> str:
    """Append a line to ``path`` (one per start of the task), then sleep."""
    with open(path, "a") as f:
        f.write("started\n")
    time.sleep(seconds)
    return path


def _starts(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.exists() else 0


def _wait_gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] == "Z"


def test_waiting_tasks_can_always_be_cancelled_and_a_started_one_cannot(runner: ProcessRunner, tmp_path: Path) -> None:
    # The executor's queue handed a task or two to its workers' queue early, where they could no longer be
    # cancelled; here a task reaches a worker only when the worker is free.
    marks = [tmp_path / f"{i}.txt" for i in range(2)]
    busy = [runner.submit(_mark_and_sleep, str(m), 3600) for m in marks]
    until(lambda: all(_starts(m) for m in marks), "both workers busy")
    waiting = [runner.submit(operator.add, i, 1) for i in range(4)]
    assert all(f.cancel() for f in waiting)
    assert not any(f.cancel() for f in busy) and not any(f.cancelled() for f in busy)


def _log_start_then_wait(log: str, name: str, release: str) -> None:
    """Append ``name`` to ``log`` as the task starts; return once the file ``release`` exists."""
    with open(log, "a") as f:
        f.write(name + "\n")
    while not os.path.exists(release):
        time.sleep(0.01)


def test_owners_share_the_workers_however_many_tasks_they_queue(runner: ProcessRunner, tmp_path: Path) -> None:
    # Key 1 queues eight tasks and holds both workers; key 2's one task is the next to start when a
    # worker frees (first come first served ran it after all of key 1's).
    log, release = tmp_path / "starts.txt", tmp_path / "release"
    first = [runner.submit_for("key:1", _log_start_then_wait, str(log), f"a{i}", str(release)) for i in range(8)]
    until(lambda: _starts(log) == 2, "key 1 on both workers")
    other = runner.submit_for("key:2", _log_start_then_wait, str(log), "b", str(release))
    release.touch()
    other.result()
    for f in first:
        f.result()
    order = log.read_text().split()
    # both workers free at once: b and a2 start together (either may write first); never a2, a3, ..., b
    assert "b" in order[2:4], order


def test_a_killed_worker_costs_only_its_own_task(runner: ProcessRunner, tmp_path: Path) -> None:
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    fa = runner.submit(_mark_and_sleep, str(a), 2.0)
    fb = runner.submit(_mark_and_sleep, str(b), 30.0)
    until(lambda: _starts(a) and _starts(b), "both tasks started")
    victim = next(pid for pid in runner.pool.pids if f"{pid}" in _task_owner_pid(runner, fb))
    os.kill(victim, signal.SIGKILL)
    assert fa.result() == str(a) and _starts(a) == 1, "the other worker's task ran once, undisturbed"
    until(lambda: _starts(b) == 2, "the killed task runs again on a new worker")
    os.kill(int(_task_owner_pid(runner, fb)), signal.SIGKILL)  # its second death: retries=1 are used up
    with pytest.raises(WorkerDiedError, match="died each of the 2 times"):
        fb.result()
    assert runner.submit(operator.mul, 6, 7).result() == 42  # and the pool works on


def _task_owner_pid(runner: ProcessRunner, fut: concurrent.futures.Future[object]) -> str:
    """The pid (as text) of the worker running ``fut``'s task."""
    pool = runner.pool
    with pool._lock:
        for w in pool._pool:
            if w.task is not None and w.task.future is fut:
                return str(w.proc.pid)
    return ""


def test_a_task_over_the_memory_limit_fails_clearly_and_the_worker_lives_on(tmp_path: Path) -> None:
    import numpy as np

    r = ProcessRunner(1, memory_limit_mb=1024)
    try:
        pids = r.pool.pids
        with pytest.raises(WorkerMemoryError, match="SQUEAL_WORKER_MEMORY_MB"):
            r.submit(np.ones, 2 * 2**30 // 8).result()  # 2 GB
        assert r.submit(operator.add, 20, 22).result() == 42
        assert r.pool.pids == pids and r.pool.deaths == 0
    finally:
        r.close()


def test_stop_ends_a_running_task_within_seconds(runner: ProcessRunner, tmp_path: Path) -> None:
    mark = tmp_path / "m.txt"
    fut = runner.submit(_mark_and_sleep, str(mark), 3600)
    until(lambda: _starts(mark), "the task started")
    runner.stop(fut)
    with pytest.raises(TaskStoppedError):
        fut.result()
    assert runner.submit(operator.add, 1, 1).result() == 2


def test_close_with_busy_workers_kills_them_at_once(tmp_path: Path) -> None:
    r = ProcessRunner(2)
    marks = [tmp_path / f"{i}.txt" for i in range(2)]
    futs = [r.submit(_mark_and_sleep, str(m), 3600) for m in marks]
    until(lambda: all(_starts(m) for m in marks), "both workers busy")
    pids = r.pool.pids
    r.close()  # the old pool's shutdown waited for its running tasks (an hour here)
    assert all(_wait_gone(p) for p in pids)
    for f in futs:
        with pytest.raises(RuntimeError, match="stopping"):
            f.result()


_GROUP_SIGNAL = """
import os, signal, sys, time
from service.jobs.runners import ProcessRunner

def main():
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # this parent survives its group's signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    r = ProcessRunner(1)
    pid = r.submit(os.getpid).result()
    os.killpg(os.getpgid(0), signal.SIGTERM)  # e.g. `kill -TERM -PGID`, or a test harness stopping the server
    os.killpg(os.getpgid(0), signal.SIGINT)  # Ctrl-C in a terminal
    print(r.submit(os.getpid).result() == pid, r.pool.deaths, flush=True)
    r.close()

if __name__ == "__main__":
    main()
"""


def test_a_signal_to_the_servers_process_group_does_not_kill_its_workers(tmp_path: Path) -> None:
    """Why a worker died where no test killed one: the tests stop a server with a SIGTERM to its process
    group, which reached the pool's workers too; the server took their deaths for crashes and replaced the
    pool, resubmitting a running sweep while it shut down. Workers now run in their own process group and
    the server stops them itself."""
    script = tmp_path / "group.py"
    script.write_text(_GROUP_SIGNAL)
    out = subprocess.run(
        [sys.executable, str(script)],
        capture_output=True,
        text=True,
        start_new_session=True,
        check=True,
        cwd=Path(__file__).resolve().parents[2],
        timeout=600,  # a hang guard only
    )
    assert out.stdout.split() == ["True", "0"], out.stdout + out.stderr


async def test_a_cancelled_study_stops_its_running_chunk_at_once(tmp_path: Path) -> None:
    """One worker; a study of long chunks holds it. ``/readyz`` answers while the worker is busy (it
    queued a task behind the study's), and ``DELETE`` of the study kills the worker running its chunk
    at once (the chunk ran to its end), so the next request is served by a new worker."""
    from service import Settings
    from tests.support.waiting import until_async

    from .conftest import SMALL, running_api, sqlite_url

    settings = Settings(
        database_url=sqlite_url(tmp_path),
        runner="process",
        workers=1,
        chunk_samples=2**20,  # seconds of computing per chunk
        max_samples_per_point=2**22,
        max_running_per_key=10,
    )
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]},
        "samples": 2**22,
        "seed": 1,
    }
    async with running_api(settings) as api, api.client() as c, api.client(api.other_key) as other:
        runner = api.app.state.manager.runner
        (worker,) = runner.pool.pids
        sid = (await c.post("/v1/studies", json=body)).json()["id"]

        async def computing() -> bool:
            return runner.pool.running == 1

        await until_async(computing, "the study's first chunk running in the worker")
        assert (await c.get("/readyz")).json()["checks"]["executor"] == "ok"
        assert runner.pool.queued >= 1  # A's next chunk waits
        r = await c.delete(f"/v1/studies/{sid}")
        assert r.status_code == 200, r.text

        async def replaced() -> bool:
            return worker not in runner.pool.pids

        await until_async(replaced, "the chunk's worker killed and replaced")
        assert runner.pool.queued == 0
        analysis = await other.post("/v1/analyses", json={"mu": 0.3, "params": SMALL})
        assert analysis.status_code == 200, analysis.text
