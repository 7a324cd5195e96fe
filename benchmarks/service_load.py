"""Load benchmark of the service: concurrent clients polling a study's status while it runs.

Starts ``squeal-service serve`` (process pool, SQLite) on 127.0.0.1, submits a long study, lets
``--clients`` asyncio clients poll ``GET /v1/studies/{id}`` for ``--duration`` seconds (each every
``--interval`` seconds; ``0`` for back-to-back requests), and reports requests per second and latency
percentiles. Run from the repository root::

    .venv/bin/python benchmarks/service_load.py [--clients 50] [--duration 30] [--interval 0.5] [--client raw]
        [--mixed] [--baseline REF [--baseline-hide MODULES] [--rounds N]]

``--mixed`` adds the rest of a mixed workload during the same time (a list of studies every 0.5 s,
``/metrics`` every second, one synchronous sweep per second) and reports p50/p99 and errors of each;
any error fails the run.

``--baseline REF`` runs the service of git commit ``REF`` (its ``squeal_model`` and ``service``,
from ``git archive``, in the same virtual environment) alternately with this tree's, ``--rounds``
times each, so that both meet the same machine load; ``--baseline-hide httptools,uvloop`` keeps
dependencies that ``REF`` did not have out of its server. Every run reports the machine's load
average before and after, the server process's CPU time per request (all its threads, all
requests, the study's chunk ingestion included, which grows with the samples the workers get done)
and the longest late wake-ups of an idle process beside the service (the machine's own delays).

Each client holds its own keep-alive HTTP/1.1 connection. ``--client raw`` (the default) speaks
HTTP/1.1 over asyncio streams (about 0.1 ms of client CPU per request), so that the latencies are the
service's and not the load generator's; ``--client httpx`` shares one ``httpx.AsyncClient`` (pool of
``--clients`` connections) as the first version of this script did: on the 2-core machine that client
alone spends about 5 ms of CPU per request, i.e. some 250 ms per round of 50 requests, which it
counts as latency.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.support.servers import create_key, service_process


async def poll_raw(
    url: str, key: str, sid: str, clients: int, duration: float, interval: float, started: list[float]
) -> tuple[list[float], int]:
    """``clients`` connections, each sending ``GET /v1/studies/{sid}`` and reading the JSON answer.

    ``started`` gets the ``perf_counter`` time at which each request (in the order of the latencies) began.
    """
    parsed = httpx.URL(url)
    host, port = parsed.host, parsed.port or 80
    request = (
        f"GET /v1/studies/{sid} HTTP/1.1\r\nHost: {host}:{port}\r\nAuthorization: Bearer {key}\r\n"
        "Accept: application/json\r\n\r\n"
    ).encode()
    latencies: list[float] = []
    errors = 0
    stop = time.monotonic() + duration

    async def client() -> None:
        nonlocal errors
        reader, writer = await asyncio.open_connection(host, port)
        try:
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                writer.write(request)
                head = await reader.readuntil(b"\r\n\r\n")
                status_line, *header_lines = head.decode("latin-1").split("\r\n")
                headers = dict(line.split(": ", 1) for line in header_lines if line)
                lengths = [v for k, v in headers.items() if k.lower() == "content-length"]
                if not lengths:
                    raise RuntimeError(f"answer without Content-Length: {head!r}")
                body = await reader.readexactly(int(lengths[0]))
                ok = status_line.split(" ", 2)[1] == "200" and json.loads(body)["id"] == sid
                latencies.append(time.perf_counter() - t0)
                started.append(t0)
                if not ok:
                    errors += 1
                if interval > 0:
                    await asyncio.sleep(max(0.0, interval - (time.perf_counter() - t0)))
        finally:
            writer.close()
            await writer.wait_closed()

    await asyncio.gather(*(client() for _ in range(clients)))
    return latencies, errors


async def poll_httpx(
    url: str, key: str, sid: str, clients: int, duration: float, interval: float, started: list[float]
) -> tuple[list[float], int]:
    """``clients`` tasks sharing one ``httpx.AsyncClient`` with a pool of ``clients`` connections."""
    latencies: list[float] = []
    errors = 0
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(
        base_url=url, headers={"Authorization": f"Bearer {key}"}, limits=limits, timeout=30
    ) as c:
        stop = time.monotonic() + duration

        async def client() -> None:
            nonlocal errors
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                r = await c.get(f"/v1/studies/{sid}")
                latencies.append(time.perf_counter() - t0)
                started.append(t0)
                if r.status_code != 200:
                    errors += 1
                if interval > 0:
                    await asyncio.sleep(max(0.0, interval - (time.perf_counter() - t0)))

        await asyncio.gather(*(client() for _ in range(clients)))
    return latencies, errors


async def mixed(url: str, key: str, duration: float) -> dict[str, tuple[list[float], int]]:
    """The rest of a mixed workload, for ``duration`` seconds: a list of studies every 0.5 s, the
    metrics every second, and one synchronous sweep per second (sequential: the next starts a second
    after the previous one started, or when it ended if it took longer). Non-2xx answers are errors."""
    out: dict[str, tuple[list[float], int]] = {}
    stop = time.monotonic() + duration
    sweep = {"mu_start": 0.1, "mu_stop": 0.5, "mu_step": 0.05}

    async with httpx.AsyncClient(base_url=url, headers={"Authorization": f"Bearer {key}"}, timeout=60) as c:

        async def loop(name: str, period: float, call: Any) -> None:
            latencies: list[float] = []
            errors = 0
            while time.monotonic() < stop:
                t0 = time.perf_counter()
                r = await call()
                latencies.append(time.perf_counter() - t0)
                errors += not r.is_success
                await asyncio.sleep(max(0.0, period - (time.perf_counter() - t0)))
            out[name] = (latencies, errors)

        await asyncio.gather(
            loop("list", 0.5, lambda: c.get("/v1/studies", params={"limit": 20})),
            loop("metrics", 1.0, lambda: c.get("/metrics")),
            loop("sweep", 1.0, lambda: c.post("/v1/sweeps", json=sweep)),
        )
    return out


def _stats(latencies: list[float], errors: int) -> dict[str, Any]:
    a = np.array(latencies) * 1e3
    return {
        "requests": int(a.size),
        "errors": errors,
        "p50_ms": round(float(np.percentile(a, 50)), 2) if a.size else None,
        "p99_ms": round(float(np.percentile(a, 99)), 2) if a.size else None,
    }


#: A process that only sleeps 5 ms at a time, beside the service: how late it wakes up is the machine's
#: own scheduling delay (other jobs' load), which every process on it, the service and the clients too, meets.
_CANARY = """
import json, sys, time
stop, late = time.perf_counter() + float(sys.argv[1]), []
while time.perf_counter() < stop:
    t0 = time.perf_counter()
    time.sleep(0.005)
    over = time.perf_counter() - t0 - 0.005
    if over > 0.03:
        late.append((t0, over))
print(json.dumps(late))
"""


def _cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` (all its threads; not its children) in seconds."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _commit(ref: str = "HEAD") -> str:
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(["git", "rev-parse", "--short", ref], cwd=root, capture_output=True, text=True, check=True)
    commit = out.stdout.strip()
    if ref == "HEAD":
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root, capture_output=True)
        commit += "+changes" if dirty.stdout.strip() else ""
    return commit


def _checkout(ref: str, into: Path, hide: list[str]) -> dict[str, str]:
    """The code of ``ref`` (``git archive``) in ``into``; the environment that makes a server run it.

    ``PYTHONPATH`` comes before the editable install of this tree, so the server and its workers
    import ``service`` and ``squeal_model`` from ``ref``. Each module of ``hide`` is made to fail
    to import (e.g. a dependency that ``ref`` did not have yet, which uvicorn would pick up).
    """
    root = Path(__file__).resolve().parents[1]
    code = into / "code"
    code.mkdir()
    archive = subprocess.run(
        ["git", "archive", ref, "squeal_model", "service"], cwd=root, capture_output=True, check=True
    )
    subprocess.run(["tar", "-x", "-C", str(code)], input=archive.stdout, check=True)
    for name in hide:
        (code / name).mkdir()
        (code / name / "__init__.py").write_text(f"raise ImportError('{name} hidden by the benchmark baseline')\n")
    return {"PYTHONPATH": str(code)}


def run_once(args: argparse.Namespace, code_env: dict[str, str] | None = None) -> dict[str, Any]:
    """One run: a server (of this tree, or of the code that ``code_env`` points to), a study, the load."""
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            "SQUEAL_DATABASE_URL": f"sqlite:///{tmp}/bench.db",
            "SQUEAL_WORKERS": str(args.workers),
            "SQUEAL_RUNNER": "process",
            "SQUEAL_LOG_LEVEL": "warning",
            **(code_env or {}),
        }
        key = create_key(env, "bench")
        with service_process(env, Path(tmp) / "server.log") as server:
            headers = {"Authorization": f"Bearer {key}"}
            body = {
                "grid": {"mu": [0.3], "sigma_mpa": [100.0, 200.0, 300.0], "patch_mm": [1.0, 2.0, 5.0]},
                "samples": args.samples,
                "seed": 1,
            }
            sid = httpx.post(f"{server.url}/v1/studies", json=body, headers=headers).json()["id"]
            while httpx.get(f"{server.url}/v1/studies/{sid}", headers=headers).json()["progress"]["done"] == 0:
                time.sleep(0.2)
            poll = poll_raw if args.client == "raw" else poll_httpx
            started: list[float] = []
            canary = subprocess.Popen(
                [sys.executable, "-c", _CANARY, str(args.duration)], stdout=subprocess.PIPE, text=True
            )
            load0, cpu0, server_cpu0 = os.getloadavg()[0], time.process_time(), _cpu_s(server.proc.pid)
            t_start = time.perf_counter()

            async def run() -> tuple[tuple[list[float], int], dict[str, tuple[list[float], int]]]:
                polling = poll(server.url, key, sid, args.clients, args.duration, args.interval, started)
                if not args.mixed:
                    return await polling, {}
                status_, others_ = await asyncio.gather(polling, mixed(server.url, key, args.duration))
                return status_, others_

            (lat, errors), others = asyncio.run(run())
            client_cpu = time.process_time() - cpu0
            server_cpu = _cpu_s(server.proc.pid) - server_cpu0
            load1 = os.getloadavg()[0]
            stalls = json.loads(canary.communicate(timeout=60)[0])
            status = httpx.get(f"{server.url}/v1/studies/{sid}", headers=headers).json()
            httpx.delete(f"{server.url}/v1/studies/{sid}", headers=headers)
    a = np.array(lat) * 1e3
    all_requests = a.size + sum(len(latencies) for latencies, _ in others.values())
    report: dict[str, Any] = {
        "requests": int(a.size),
        "errors": errors,
        "requests_per_s": round(a.size / args.duration, 1),
        "p50_ms": round(float(np.percentile(a, 50)), 2),
        "p99_ms": round(float(np.percentile(a, 99)), 2),
        "max_ms": round(float(a.max()), 2),
        "client_cpu_ms_per_request": round(1e3 * client_cpu / max(1, a.size), 3),
        "server_cpu_ms_per_request": round(1e3 * server_cpu / max(1, all_requests), 3),
        "load_average_1min_before_after": [round(load0, 2), round(load1, 2)],
        # when the slowest polls began (s after the start): stalls at one time, or spread out
        "slowest_10_at_s": sorted(round(started[i] - t_start, 2) for i in np.argsort(a)[-10:]),
        # (s after the start, ms) of the 5 longest oversleeps (> 30 ms) of an idle process beside the service
        "idle_process_late_ms": sorted(
            (round(t - t_start, 2), round(1e3 * over)) for t, over in sorted(stalls, key=lambda x: -x[1])[:5]
        ),
        "study_status_at_end": status["status"],
        "study_samples_done_at_end": status["progress"]["done"],
    }
    if args.mixed:
        report["mixed"] = {name: _stats(*result) for name, result in others.items()}
    report["ok"] = status["status"] == "running" and errors == 0 and all(e == 0 for _, e in others.values())
    return report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument(
        "--interval", type=float, default=0.5, help="seconds between one client's polls (0: back to back)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="process-pool workers")
    parser.add_argument(
        "--samples",
        type=int,
        default=1_000_000,
        help="samples per grid point of the 9-point study (enough that it runs for the whole --duration)",
    )
    parser.add_argument(
        "--client", choices=("raw", "httpx"), default="raw", help="load generator (see the module docstring)"
    )
    parser.add_argument(
        "--mixed",
        action="store_true",
        help="also list studies every 0.5 s, read /metrics every second and run one sync sweep per second",
    )
    parser.add_argument(
        "--baseline",
        metavar="REF",
        help="also run the service of git commit REF, alternately with this tree's (same machine load)",
    )
    parser.add_argument(
        "--baseline-hide",
        metavar="MODULES",
        default="",
        help="comma-separated modules the baseline's server may not import (dependencies REF did not have)",
    )
    parser.add_argument("--rounds", type=int, default=1, help="runs of each code (alternating with --baseline)")
    args = parser.parse_args()
    settings = {
        "clients": args.clients,
        "duration_s": args.duration,
        "interval_s": args.interval,
        "workers": args.workers,
        "client": args.client,
        "cpus": os.cpu_count(),
    }
    runs: dict[str, list[dict[str, Any]]] = {_commit(): []}
    with tempfile.TemporaryDirectory() as tmp:
        baseline_env = None
        if args.baseline:
            hide = [m for m in args.baseline_hide.split(",") if m]
            baseline_env = _checkout(args.baseline, Path(tmp), hide)
            baseline_name = f"baseline {_commit(args.baseline)}" + (f" (without {', '.join(hide)})" if hide else "")
            runs = {baseline_name: [], **runs}
        for _ in range(args.rounds):
            for name in runs:
                code_env = baseline_env if name.startswith("baseline") else None
                runs[name].append(run_once(args, code_env))
                print(f"{name}: {json.dumps(runs[name][-1])}", file=sys.stderr, flush=True)
    if len(runs) == 1 and args.rounds == 1:
        ((name, (only,)),) = runs.items()
        report: dict[str, Any] = {**settings, "commit": name, **only}
    else:
        report = {**settings, "runs": runs}
    print(json.dumps(report, indent=2))
    return 0 if all(r["ok"] for rs in runs.values() for r in rs) else 1


if __name__ == "__main__":
    sys.exit(main())
