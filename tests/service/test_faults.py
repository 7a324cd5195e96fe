"""The service's promises under faults, each against a real ``squeal-service serve`` process.

Read top to bottom, this module is what the service guarantees when things go wrong:

1. A worker process killed mid-study (``kill -9``, OOM) does not fail the study: only its chunk
   runs again, on a new worker, and the result is exactly ``squeal study``'s. After the fault new
   studies run at once (no in-flight slot is lost).
2. ``kill -9`` of the server leaves no orphan processes: pool workers exit when their parent dies.
3. ``SIGTERM`` stops the server within ``SQUEAL_SHUTDOWN_TIMEOUT_S`` even while clients follow
   studies over Server-Sent Events and every worker is busy; each stream ends with a ``stopping``
   event, running work is abandoned, and the study resumes at the next start, nothing lost.
4. The per-key running-study limit holds under concurrent submissions
   (``tests/service/test_keys.py``, SQLite and PostgreSQL).
5. A client that disconnects from a synchronous sweep stops its work: the sweep stops in its worker
   between two batches of friction coefficients, and its slot is free at once for the next request.
   Queued analyses of clients that have gone never compute.
6. PostgreSQL stopped and started under a running study: the study waits for the database and goes
   on, nothing is lost, and the result is exactly ``squeal study``'s.

Every wait is on a state (a study's progress, a process gone, a counter), never on the clock:
:func:`tests.support.waiting.until` fails only after its hang guard.

These tests are marked ``faults`` (deselect locally with ``-m "not faults"``); CI runs them.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support.servers import create_key, descendants, pool_workers, processes, service_process
from tests.support.waiting import until

from .conftest import SMALL, assert_points_equal_library
from .test_server import server_env, wait_for

pytestmark = [pytest.mark.service, pytest.mark.faults]


def _cpu_ticks(pid: int) -> int:
    """User + system CPU time of ``pid`` in clock ticks (0 once it is gone)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0
    return int(fields[11]) + int(fields[12])


def _wait_workers(server_pid: int, n: int, exclude: set[int]) -> list[int]:
    def found() -> list[int]:
        workers = [w for w in pool_workers(server_pid) if w not in exclude]
        return workers if len(workers) >= n else []

    return until(found, f"{n} new pool workers")


def _ready_workers(server: Any, exclude: set[int]) -> list[int]:
    """The pool workers that have started (the server logs each at level info), not killed ones."""
    text = server.log_text()
    return [w for w in pool_workers(server.proc.pid) if w not in exclude and f"worker process {w} is ready" in text]


def _busy_worker(server: Any, exclude: set[int]) -> int:
    """A pool worker that has started and is computing (its CPU time grows), not one starting or idle."""

    def computing() -> int:
        for w in _ready_workers(server, exclude):
            t0 = _cpu_ticks(w)
            time.sleep(0.05)
            if _cpu_ticks(w) > t0:
                return w
        return 0

    return until(computing, "a computing pool worker")


def test_killed_worker_does_not_fail_the_study_and_new_studies_run(tmp_path: Path) -> None:
    env = {**server_env(tmp_path), "SQUEAL_LOG_LEVEL": "info"}
    key = create_key(env)
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [150.0, 300.0], "patch_mm": [2.0, 4.0]},
        "samples": 8192,
        "seed": 9,
    }
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as c,
    ):
        sid = c.post("/v1/studies", json=body).json()["id"]
        killed: set[int] = set()
        for round_ in (1, 2):  # two kills in a row, each while the study computes
            before = wait_for(c, sid, lambda s, r=round_: s["progress"]["done"] >= 2048 * r)
            assert before["status"] == "running", "the study must still run when its worker is killed"
            victim = _busy_worker(server, killed)
            os.kill(victim, signal.SIGKILL)
            killed.add(victim)
        final = wait_for(c, sid, lambda s: s["status"] == "succeeded")
        assert final["error"] is None and final["progress"]["done"] == 4 * 8192
        assert_points_equal_library(body, c.get(f"/v1/studies/{sid}/result").json())
        assert server.log_text().count("a worker process died (signal 9") == 2, server.log_text()
        # After the faults a new study runs at once: no chunk slot was lost with the dead workers.
        small = {**body, "grid": {"mu": [0.3], "sigma_mpa": [150.0], "patch_mm": [2.0]}, "samples": 2048}
        sid2 = c.post("/v1/studies", json=small).json()["id"]
        wait_for(c, sid2, lambda s: s["status"] == "succeeded")
        assert c.get("/readyz").json()["checks"] == {"database": "ok", "executor": "ok"}


def test_kill_9_of_the_server_leaves_no_orphan_processes(tmp_path: Path) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    grid = {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]}
    body = {"params": SMALL, "grid": grid, "samples": 50_000, "seed": 1}
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as c,
    ):
        sid = c.post("/v1/studies", json=body).json()["id"]
        wait_for(c, sid, lambda s: s["progress"]["done"] > 0)
        workers = _wait_workers(server.proc.pid, 2, set())
        family = set(descendants(server.proc.pid))
        assert set(workers) <= family
        os.kill(server.proc.pid, signal.SIGKILL)  # the server alone, not its process group
        server.proc.wait()
        until(lambda: not (family & set(processes())), "the server's workers to exit")


def _follow(url: str, key: str, sid: str, events: list[tuple[str, Any]]) -> None:
    with (
        httpx.Client(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=60) as c,
        c.stream("GET", f"/v1/studies/{sid}/events") as stream,
    ):
        name = None
        for line in stream.iter_lines():
            if line.startswith("event: "):
                name = line[len("event: ") :]
            elif line.startswith("data: ") and name:
                events.append((name, json.loads(line[len("data: ") :])))


def test_sigterm_with_event_streams_stops_in_bounded_time_and_the_study_resumes(tmp_path: Path) -> None:
    env = server_env(tmp_path)
    key = create_key(env)
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0, 4.0]},
        "samples": 102_400,
        "seed": 4,
    }
    headers = {"Authorization": f"Bearer {key}"}
    with (
        service_process(env, tmp_path / "server1.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=30) as c,
    ):
        sid = c.post("/v1/studies", json=body).json()["id"]
        wait_for(c, sid, lambda s: s["progress"]["done"] > 0)
        streams = [[] for _ in range(3)]  # type: list[list[tuple[str, Any]]]
        followers = [threading.Thread(target=_follow, args=(server.url, key, sid, ev)) for ev in streams]
        for t in followers:
            t.start()
        until(lambda: all(streams), "every follower's first event")
        assert c.get(f"/v1/studies/{sid}").json()["status"] == "running", "SIGTERM must come mid-study"
        start = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        server.proc.wait()
        stopped_in = time.monotonic() - start
        for t in followers:
            t.join()
    assert stopped_in < SHUTDOWN_S + SLACK_S, f"SIGTERM took {stopped_in:.1f} s"
    for events in streams:
        assert events[-1][0] == "stopping", events[-1]
        assert events[-1][1]["status"] == "running"
    with (
        service_process(env, tmp_path / "server2.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=30) as c,
    ):
        final = wait_for(c, sid, lambda s: s["status"] == "succeeded")
        assert final["progress"]["done"] == 2 * 102_400
        assert_points_equal_library(body, c.get(f"/v1/studies/{sid}/result").json())


async def test_dask_runner_survives_a_killed_worker(tmp_path: Path) -> None:
    """The same promise on a Dask cluster: the scheduler reruns a dead worker's tasks elsewhere."""
    import asyncio

    from distributed import Client

    from service import Settings
    from tests.support.servers import dask_cluster

    from .conftest import running_api, sqlite_url, wait_status

    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [150.0, 300.0], "patch_mm": [2.0]},
        "samples": 8192,
        "seed": 12,
    }
    with dask_cluster(workers=2, log_dir=tmp_path) as address:
        settings = Settings(database_url=sqlite_url(tmp_path), dask_scheduler=address)
        async with running_api(settings) as api, api.client() as c:
            sid = (await c.post("/v1/studies", json=body)).json()["id"]
            while (await c.get(f"/v1/studies/{sid}")).json()["progress"]["done"] == 0:
                await asyncio.sleep(0.05)
            with Client(address, timeout=30) as client:
                pids = client.run(os.getpid)
            os.kill(next(iter(pids.values())), signal.SIGKILL)
            study = await wait_status(c, sid, ("succeeded", "failed"))
            assert study["status"] == "succeeded", study
            assert_points_equal_library(body, (await c.get(f"/v1/studies/{sid}/result")).json())


def _metric(text: str, name: str) -> float:
    for line in text.splitlines():
        if line.startswith(name + " "):
            return float(line.split()[1])
    raise AssertionError(f"{name} not in /metrics:\n{text}")


#: A sweep that computes for seconds: 100 001 friction coefficients at 2000 columns (about 4 s of
#: computing on a quiet machine, then seconds of JSON, where the stop token is not looked at; with
#: 50 001 the computing could end before the client left, and the answer was then made in full).
#: The task looks at its stop token after every 2048 of them.
BIG_SWEEP = {"mu_start": 0.0, "mu_stop": 1.0, "mu_step": 1e-5, "params": {"nx": 2000, "nz": 10}}


def _one_worker_env(tmp_path: Path, sync_requests: int) -> dict[str, str]:
    """A server with one pool worker and limits raised for :data:`BIG_SWEEP`."""
    return {
        **server_env(tmp_path),
        "SQUEAL_WORKERS": "1",
        "SQUEAL_MAX_SYNC_REQUESTS": str(sync_requests),
        "SQUEAL_MAX_SWEEP_POINTS": "100001",
        "SQUEAL_MAX_SWEEP_COST": str(10**10),
    }


def test_a_client_that_disconnects_from_a_sync_sweep_stops_its_work(tmp_path: Path) -> None:
    # One pool worker: the next request is served only once the abandoned sweep has left it.
    env = _one_worker_env(tmp_path, sync_requests=1)
    key = create_key(env)
    big = BIG_SWEEP
    small = {"mu_start": 0.1, "mu_stop": 0.5, "mu_step": 0.05, "params": SMALL}
    headers = {"Authorization": f"Bearer {key}"}
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=60) as c,
    ):
        assert c.post("/v1/sweeps", json=small).status_code == 200  # the pool's workers have started
        with pytest.raises(httpx.ReadTimeout):  # the client gives up after 1 s and closes its connection
            httpx.post(f"{server.url}/v1/sweeps", json=big, headers=headers, timeout=1.0)
        gone = time.monotonic()
        # The one synchronous slot is busy while the sweep computes; it is free again once the sweep
        # has stopped, long before the sweep would have finished.
        r = until(lambda: (r := c.post("/v1/sweeps", json=small)).status_code != 429 and r, "the slot to free")
        freed_in = time.monotonic() - gone
        assert r.status_code == 200, r.text
        metrics = c.get("/metrics").text
        assert _metric(metrics, 'squeal_sync_abandoned_total{reason="disconnected"}') == 1
        assert _metric(metrics, 'squeal_sync_stopped_total{reason="disconnected"}') == 1
        # For comparison: the same sweep to its end (a client that waits).
        start = time.monotonic()
        assert c.post("/v1/sweeps", json=big, timeout=300).status_code == 200
        full = time.monotonic() - start
    print(f"slot free {freed_in:.2f} s after the client left; the whole sweep takes {full:.2f} s")
    assert freed_in < full / 2, (freed_in, full)


def _poll(c: httpx.Client, path: str) -> httpx.Response:
    r = c.get(path)
    assert r.status_code in (200, 503), (r.status_code, r.text)  # a snapshot, or "the database is away"; never 500
    if r.status_code == 503:
        assert "the database is unavailable" in r.json()["detail"] and r.headers["retry-after"], r.text
    return r


def test_a_database_restart_under_a_running_study_loses_nothing(tmp_path: Path) -> None:
    from tests.support.postgres import postgres_cluster

    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [150.0, 300.0], "patch_mm": [2.0]},
        "samples": 32_768,
        "seed": 5,
    }
    with postgres_cluster() as pg:
        env = {**server_env(tmp_path), "SQUEAL_DATABASE_URL": pg.url}
        key = create_key(env)
        with (
            service_process(env, tmp_path / "server.log") as server,
            httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=30) as c,
        ):
            sid = c.post("/v1/studies", json=body).json()["id"]
            before = wait_for(c, sid, lambda s: s["progress"]["done"] >= 2048)
            assert before["status"] == "running", "the database must go away mid-study"
            pg.stop()  # sessions terminated, connections refused
            # 503 once the key cache and the status snapshot have expired (never 500 meanwhile)
            until(lambda: _poll(c, f"/v1/studies/{sid}").status_code == 503, "503 while the database is away")
            assert c.get("/readyz").status_code == 503
            pg.start()

            def succeeded() -> httpx.Response | None:
                r = _poll(c, f"/v1/studies/{sid}")
                if r.status_code != 200:
                    return None
                assert r.json()["status"] in ("running", "succeeded"), r.json()
                return r if r.json()["status"] == "succeeded" else None

            final = until(succeeded, "the study to succeed after the restart").json()
            assert final["error"] is None and final["progress"]["done"] == 2 * 32_768
            assert_points_equal_library(body, c.get(f"/v1/studies/{sid}/result").json())
            log = server.log_text()
            assert "the database is unavailable" in log and "the database is back" in log, log
            assert "Traceback" not in log, log
            small = {**body, "samples": 1024}
            sid2 = c.post("/v1/studies", json=small).json()["id"]
            wait_for(c, sid2, lambda s: s["status"] == "succeeded")


def _stopped(c: httpx.Client) -> float:
    return _metric(c.get("/metrics").text, 'squeal_sync_stopped_total{reason="disconnected"}')


def test_queued_analyses_of_clients_that_disconnect_are_dropped(tmp_path: Path) -> None:
    # One pool worker, busy with a long sweep: analyses queue behind it. Their clients give up; the
    # analyses never compute, on /v1/analyses and on the page's route: a task reaches a worker only
    # when the worker is free, so both are still in the pool's queue and are cancelled there.
    # (The executor's queue had handed one to its worker's call queue, where it could not be
    # cancelled: its drop waited for the sweep's end, seconds or minutes on a busy machine.)
    env = _one_worker_env(tmp_path, sync_requests=3)
    key = create_key(env)
    headers = {"Authorization": f"Bearer {key}"}
    big = BIG_SWEEP
    analysis = {"mu": 0.3, "field": {"sigma_mpa": 300, "patch_mm": 2, "seed": 1}}
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=None) as c,
    ):
        assert c.post("/v1/analyses", json=analysis).status_code == 200
        worker = _wait_workers(server.proc.pid, 1, set())[0]
        answers: list[int] = []

        def sweep() -> None:
            with httpx.Client(base_url=server.url, headers=headers, timeout=None) as own:
                answers.append(own.post("/v1/sweeps", json=big).status_code)

        busy = threading.Thread(target=sweep)
        busy.start()
        t0 = _cpu_ticks(worker)
        until(lambda: _cpu_ticks(worker) > t0 + 20, "the sweep computing in the one worker")
        for path in ("/v1/analyses", "/ui/api/analysis"):
            with pytest.raises(httpx.ReadTimeout):
                httpx.post(f"{server.url}{path}", json=analysis, headers=headers, timeout=1.5)
        until(lambda: _stopped(c) >= 2, "both queued analyses dropped")
        busy.join()
        assert answers == [200]
        metrics = c.get("/metrics").text
        assert _metric(metrics, 'squeal_sync_abandoned_total{reason="disconnected"}') == 2
        assert _metric(metrics, 'squeal_sync_stopped_total{reason="disconnected"}') == 2


#: SQUEAL_SHUTDOWN_TIMEOUT_S (its default) and what the interpreter's own exit may add on a busy machine.
SHUTDOWN_S = 10.0
SLACK_S = 3.0


def test_sigterm_with_every_worker_busy_exits_within_the_shutdown_timeout(tmp_path: Path) -> None:
    """``SIGTERM`` while a long synchronous sweep and a study hold both workers: the server exits within
    ``SQUEAL_SHUTDOWN_TIMEOUT_S`` (it waited for the running tasks: 144 s measured), and the study
    resumes at the next start with nothing lost."""
    env = {
        **_one_worker_env(tmp_path, sync_requests=1),
        "SQUEAL_WORKERS": "2",
        "SQUEAL_CHUNK_SAMPLES": str(2**19),  # seconds of computing per chunk
        "SQUEAL_MAX_SAMPLES_PER_POINT": str(2**20),
        "SQUEAL_MAX_SWEEP_POINTS": "1000001",
        "SQUEAL_MAX_SWEEP_COST": str(10**11),
        "SQUEAL_LOG_LEVEL": "info",
    }
    key = create_key(env)
    headers = {"Authorization": f"Bearer {key}"}
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]},
        "samples": 2**20,
        "seed": 3,
    }
    sweep = {**BIG_SWEEP, "mu_step": 1e-6}  # 1 000 001 friction coefficients: a minute of computing or more
    with (
        service_process(env, tmp_path / "server1.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=None) as c,
    ):
        workers = until(lambda: len(w := _ready_workers(server, set())) == 2 and w, "both workers started")
        sid = c.post("/v1/studies", json=body).json()["id"]
        answers: list[object] = []

        def long_sweep() -> None:
            with httpx.Client(base_url=server.url, headers=headers, timeout=None) as own:
                try:
                    answers.append(own.post("/v1/sweeps", json=sweep).status_code)
                except httpx.HTTPError as exc:
                    answers.append(type(exc).__name__)

        sweeper = threading.Thread(target=long_sweep)
        sweeper.start()
        ticks = {w: _cpu_ticks(w) for w in workers}
        until(lambda: all(_cpu_ticks(w) > ticks[w] + 20 for w in workers), "both workers computing")
        assert c.get(f"/v1/studies/{sid}").json()["status"] == "running"
        start = time.monotonic()
        server.proc.send_signal(signal.SIGTERM)
        server.proc.wait()
        stopped_in = time.monotonic() - start
        sweeper.join()
        until(lambda: not (set(workers) & set(processes())), "the workers gone with the server")
    print(f"SIGTERM with both workers busy: exited in {stopped_in:.1f} s")
    assert stopped_in < SHUTDOWN_S + SLACK_S, f"SIGTERM took {stopped_in:.1f} s"
    with (
        service_process(env, tmp_path / "server2.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=30) as c,
    ):
        final = wait_for(c, sid, lambda s: s["status"] == "succeeded")
        assert final["progress"]["done"] == 2**20
        assert_points_equal_library(body, c.get(f"/v1/studies/{sid}/result").json())
        assert "resuming study" in server.log_text()
