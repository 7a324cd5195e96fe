"""Issue 23, item 1: the API process's peak memory under the worst valid requests, read from ``/proc``.

A real ``squeal-service serve`` (process pool of 2 workers) gets, at once, the requests that took
the server down when their work ran in the API process or before the limits: studies of 1000
friction coefficients at 1000 x 1000 cells (the numerics probe), correlated-field analyses at
1000 x 1000 cells, the largest sweep, an uploaded 1000 x 1000 field, bodies of many keys and long
lists, figures of a 1 x 1000 x 1 grid, made-up methods. Its peak resident set (``VmHWM`` of
``/proc/PID/status``) stays under :data:`API_PEAK_BOUND_MB`, the bound docs/service.md states.
"""

from __future__ import annotations

import concurrent.futures
import io
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from tests.support.servers import create_key, service_process

pytestmark = [pytest.mark.service, pytest.mark.slow]

API_PEAK_BOUND_MB = 500
BIG = {"nx": 1000, "nz": 1000}


def _status_kb(pid: int, field: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    raise AssertionError(f"no {field} in /proc/{pid}/status")


def _worst_requests(key: str) -> list[tuple[str, str, dict[str, Any]]]:
    """(method, path, httpx keyword arguments) of the heaviest valid (or nearly valid) requests."""
    mus = [round(i * 1e-3, 3) for i in range(1000)]
    study = {"params": BIG, "grid": {"mu": mus, "sigma_mpa": [0], "patch_mm": [1]}, "samples": 1, "seed": 1}
    correlated = {"sigma_mpa": 300, "kernel": "exponential", "correlation_mm": 10, "seed": 1}
    field = io.BytesIO()
    np.save(field, np.full((1000, 1000), 3e9))
    many_keys = ("{" + ",".join(f'"k{i}": 0' for i in range(99_000)) + "}").encode()
    long_list = ('{"grid": {"mu": [' + ",".join(["0.1"] * 2_000_000) + "]}}").encode()
    json = {"Content-Type": "application/json"}
    out: list[tuple[str, str, dict[str, Any]]] = []
    out += [("POST", "/v1/studies", {"json": study})] * 6
    out += [("POST", "/v1/analyses", {"json": {"mu": 0.3, "params": BIG, "field": correlated}})] * 4
    out += [("POST", "/v1/sweeps", {"json": {"mu_start": 0, "mu_stop": 0.24, "mu_step": 0.01, "params": BIG}})] * 2
    out += [
        (
            "POST",
            "/v1/analyses/upload",
            {
                "data": {"request": '{"mu": 0.3, "params": {"nx": 1000, "nz": 1000}}'},
                "files": {"field": ("f.npy", field.getvalue())},
            },
        )
    ] * 2
    out += [("POST", "/v1/analyses", {"content": many_keys, "headers": json})] * 2
    out += [("POST", "/v1/studies", {"content": long_list, "headers": json})] * 2
    out += [(f"X{i}", "/v1/studies", {}) for i in range(200)]
    return out


def test_the_api_process_stays_under_its_memory_bound(tmp_path: Path) -> None:
    env = {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp_path / 'service.db'}",
        "SQUEAL_RUNNER": "process",
        "SQUEAL_WORKERS": "2",
        "SQUEAL_SYNC_TIMEOUT_S": "5",
        "SQUEAL_LOG_LEVEL": "warning",
    }
    key = create_key(env)
    headers = {"Authorization": f"Bearer {key}"}
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers=headers, timeout=120) as c,
    ):
        pid = server.proc.pid
        started_kb = _status_kb(pid, "VmHWM")
        # a finished study of 1 x 1000 x 1 points for the figures
        sigmas = [float(s) for s in range(1000)]
        grid = {"mu": [0.3], "sigma_mpa": sigmas, "patch_mm": [2.0]}
        r = c.post("/v1/studies", json={"params": {"nx": 30, "nz": 20}, "grid": grid, "samples": 1, "seed": 2})
        assert r.status_code == 202, r.text
        sid = r.json()["id"]
        while (study := c.get(f"/v1/studies/{sid}").json())["status"] in ("queued", "running"):
            time.sleep(0.05)
        assert study["status"] == "succeeded", study
        requests = _worst_requests(key)
        requests += [
            ("GET", f"/v1/studies/{sid}/figures/{name}.png", {})
            for name in ("unstable-vs-patch", "unstable-vs-sigma")
            for _ in range(4)
        ]
        with concurrent.futures.ThreadPoolExecutor(16) as pool:
            codes = list(pool.map(lambda req: c.request(req[0], req[1], **req[2]).status_code, requests))
        peak_kb = _status_kb(pid, "VmHWM")
        assert 500 not in codes, codes
        assert 202 in codes and 429 in codes, codes  # the studies up to the key's limit were taken, the rest refused
        text = c.get("/metrics").text
        assert len(text) < 100_000, len(text)
        for sid_ in {s["id"] for s in c.get("/v1/studies", params={"status": "queued"}).json()["data"]}:
            c.delete(f"/v1/studies/{sid_}")
    print(f"API process VmHWM: {started_kb / 1024:.0f} MB after start, {peak_kb / 1024:.0f} MB at the end")
    assert peak_kb < API_PEAK_BOUND_MB * 1024, (started_kb, peak_kb)
