"""Issue 23, item 1, for ``/v1/uq``: the API process's peak memory with the largest runs a job keeps.

A real ``squeal-service serve`` (process pool) runs a Monte-Carlo job of many cheap model runs
(2 x 2 springs) with 14 uncertain inputs, so that its per-run CSV is a few hundred megabytes,
then serves its result and its CSV twice at once. The runs go from the worker to the database
and back to the client in blocks: the API process's peak resident set (``VmHWM``) stays under
the bound of docs/service.md. (Before, the whole CSV went through the API process as one value
several times over, at the end of the job and at each download.)
"""

from __future__ import annotations

import concurrent.futures
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from squeal_model.params import make_params
from tests.support.servers import create_key, service_process

from .test_server_memory import API_PEAK_BOUND_MB, _status_kb

pytestmark = [pytest.mark.service, pytest.mark.slow]

RUNS = 800_000
_NAMES = (
    "disc_mass_kg",
    "disc_stiffness_n_per_m",
    "pad_mass_kg",
    "pad_inertia_kg_m2",
    "support_stiffness_1_n_per_m",
    "support_stiffness_2_n_per_m",
    "support_spacing_m",
    "support_displacement_m",
    "pad_length_m",
    "pad_width_m",
    "pad_thickness_m",
    "young_modulus_pa",
    "friction_arm_m",
)


def _wide_spec() -> dict[str, Any]:
    """A cheap model (2 x 2 springs) with every positive parameter uncertain (+- 5 %): long CSV rows."""
    p = make_params("paper")
    inputs: dict[str, Any] = {"mu": {"dist": "uniform", "low": 0.2, "high": 0.4}}
    for name in _NAMES:
        v = float(getattr(p, name))
        inputs[name] = {"dist": "uniform", "low": 0.95 * v, "high": 1.05 * v}
    return {"preset": "paper", "params": {"nx": 2, "nz": 2}, "inputs": inputs, "quantity": "unstable"}


def _csv_size(c: httpx.Client, job_id: str) -> tuple[int, int, bytes]:
    """(bytes, lines, first line) of the job's CSV, read as a stream."""
    size = lines = 0
    first = b""
    with c.stream("GET", f"/v1/uq/{job_id}/result.csv") as r:
        assert r.status_code == 200, r.read()
        assert r.headers["content-type"].startswith("text/csv")
        for part in r.iter_bytes():
            if not first:
                first = part.split(b"\n", 1)[0]
            size += len(part)
            lines += part.count(b"\n")
    return size, lines, first


def test_the_api_process_stays_under_its_bound_with_the_runs_of_a_large_uq_job(tmp_path: Path) -> None:
    env = {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp_path / 'service.db'}",
        "SQUEAL_RUNNER": "process",
        "SQUEAL_WORKERS": "1",
        "SQUEAL_LOG_LEVEL": "warning",
    }
    key = create_key(env)
    with (
        service_process(env, tmp_path / "server.log") as server,
        httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=600) as c,
    ):
        pid = server.proc.pid
        started_kb = _status_kb(pid, "VmHWM")
        r = c.post("/v1/uq", json={"spec": _wide_spec(), "method": "mc", "samples": RUNS, "seed": 1})
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        while (job := c.get(f"/v1/uq/{job_id}").json())["status"] in ("queued", "running"):
            time.sleep(0.5)
        assert job["status"] == "succeeded", job
        after_job_kb = _status_kb(pid, "VmHWM")
        result = c.get(f"/v1/uq/{job_id}/result")
        assert result.status_code == 200 and result.json()["model_evaluations"] == RUNS, result.text
        assert len(result.content) < 100_000  # the result holds no per-run data
        with concurrent.futures.ThreadPoolExecutor(2) as pool:
            sizes = list(pool.map(lambda _: _csv_size(c, job_id), range(2)))
        peak_kb = _status_kb(pid, "VmHWM")
    size, lines, first = sizes[0]
    assert sizes[1] == sizes[0]
    assert lines == RUNS + 1 and first == ",".join(["run", "mu", *_NAMES, "unstable"]).encode()
    print(
        f"API process VmHWM: {started_kb / 1024:.0f} MB after start, {after_job_kb / 1024:.0f} MB after the job, "
        f"{peak_kb / 1024:.0f} MB after two downloads of its {size / 2**20:.0f} MB CSV"
    )
    assert peak_kb < API_PEAK_BOUND_MB * 1024, (started_kb, after_job_kb, peak_kb)
