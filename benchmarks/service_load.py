"""Load benchmark of the service: concurrent clients polling a study's status while it runs.

Starts ``squeal-service serve`` (process pool, SQLite) on 127.0.0.1, submits a long study, lets
``--clients`` asyncio clients poll ``GET /v1/studies/{id}`` for ``--duration`` seconds (each every
``--interval`` seconds; ``0`` for back-to-back requests), and reports requests per second and latency
percentiles. Run from the repository root::

    .venv/bin/python benchmarks/service_load.py [--clients 50] [--duration 30] [--interval 0.5]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tests.support.servers import create_key, service_process


async def poll(url: str, key: str, sid: str, clients: int, duration: float, interval: float) -> tuple[list[float], int]:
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
                if r.status_code != 200:
                    errors += 1
                if interval > 0:
                    await asyncio.sleep(max(0.0, interval - (time.perf_counter() - t0)))

        await asyncio.gather(*(client() for _ in range(clients)))
    return latencies, errors


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=50)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument(
        "--interval", type=float, default=0.5, help="seconds between one client's polls (0: back to back)"
    )
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="process-pool workers")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        env = {
            "SQUEAL_DATABASE_URL": f"sqlite:///{tmp}/bench.db",
            "SQUEAL_WORKERS": str(args.workers),
            "SQUEAL_RUNNER": "process",
            "SQUEAL_LOG_LEVEL": "warning",
        }
        key = create_key(env, "bench")
        with service_process(env, Path(tmp) / "server.log") as server:
            headers = {"Authorization": f"Bearer {key}"}
            body = {
                "grid": {"mu": [0.3], "sigma_mpa": [100.0, 200.0, 300.0], "patch_mm": [1.0, 2.0, 5.0]},
                "samples": 200_000,
                "seed": 1,
            }
            sid = httpx.post(f"{server.url}/v1/studies", json=body, headers=headers).json()["id"]
            while httpx.get(f"{server.url}/v1/studies/{sid}", headers=headers).json()["progress"]["done"] == 0:
                time.sleep(0.2)
            lat, errors = asyncio.run(poll(server.url, key, sid, args.clients, args.duration, args.interval))
            status = httpx.get(f"{server.url}/v1/studies/{sid}", headers=headers).json()
            httpx.delete(f"{server.url}/v1/studies/{sid}", headers=headers)
    a = np.array(lat) * 1e3
    report = {
        "clients": args.clients,
        "duration_s": args.duration,
        "interval_s": args.interval,
        "workers": args.workers,
        "requests": int(a.size),
        "errors": errors,
        "requests_per_s": round(a.size / args.duration, 1),
        "p50_ms": round(float(np.percentile(a, 50)), 2),
        "p99_ms": round(float(np.percentile(a, 99)), 2),
        "max_ms": round(float(a.max()), 2),
        "study_status_at_end": status["status"],
        "study_samples_done_at_end": status["progress"]["done"],
    }
    print(json.dumps(report, indent=2))
    return 0 if status["status"] == "running" and errors == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
