"""The HTTP surface on the ASGI transport: status codes, bodies, error texts, pagination, idempotency, auth."""

from __future__ import annotations

import asyncio
import csv
import io
import os
import subprocess
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from sqlalchemy import select

from service import Settings
from service.db import make_engine, make_sessionmaker
from service.models import ApiKey
from squeal_model import analyse, make_params, mu_grid, sample_cell_modulus, sweep

from .conftest import SMALL, Api, assert_points_equal_library, running_api, sqlite_url, wait_status

pytestmark = pytest.mark.service

BODY: dict[str, Any] = {
    "params": SMALL,
    "grid": {"mu": [0.25, 0.35], "sigma_mpa": [300.0], "patch_mm": [2.0, 5.0]},
    "samples": 300,
    "seed": 11,
}


def tiny(seed: int = 0) -> dict[str, Any]:
    return {"params": SMALL, "grid": {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]}, "samples": 2, "seed": seed}


async def test_every_api_route_needs_a_key(api: Api) -> None:
    async with api.client(auth=False) as c:
        for method, path in [
            ("GET", "/v1/studies"),
            ("POST", "/v1/studies"),
            ("GET", "/v1/studies/x"),
            ("DELETE", "/v1/studies/x"),
            ("GET", "/v1/studies/x/result"),
            ("POST", "/v1/analyses"),
            ("POST", "/v1/sweeps"),
            ("GET", "/metrics"),
        ]:
            r = await c.request(method, path)
            assert r.status_code == 401, (method, path)
            assert r.json() == {"detail": "missing API key: send the header `Authorization: Bearer <key>`"}
            assert r.headers["www-authenticate"] == "Bearer"
        for path in ("/healthz", "/readyz", "/openapi.json", "/docs"):
            assert (await c.get(path)).status_code == 200, path
    async with api.client("sq_not-a-key") as c:
        r = await c.get("/v1/studies")
        assert r.status_code == 401
        assert r.json() == {"detail": "unknown API key"}


async def test_study_result_equals_the_library_and_its_exports(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json=BODY)
        assert r.status_code == 202, r.text
        study = r.json()
        assert r.headers["location"] == f"/v1/studies/{study['id']}"
        assert study["status"] in ("queued", "running")
        assert study["progress"]["total"] == 4 * 300
        done = await wait_status(c, study["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        assert done["progress"] == {"done": 1200, "total": 1200}
        assert done["points"] == {"done": 4, "total": 4}
        assert done["started_at"] is not None and done["finished_at"] >= done["started_at"]

        result = (await c.get(f"/v1/studies/{study['id']}/result")).json()
        assert_points_equal_library(BODY, result)

        r = await c.get(f"/v1/studies/{study['id']}/result.csv")
        assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
        rows = list(csv.DictReader(io.StringIO(r.text)))
        assert len(rows) == 4
        for row, point in zip(rows, result["points"], strict=True):
            assert float(row["patch_mm"]) == point["patch_mm"]
            assert int(row["unstable"]) == point["unstable"]
            assert float(row["unstable_fraction"]) == point["unstable_fraction"]
            assert float(row["mode2_frequency_hz_p95"]) == point["modes"][1]["frequency_hz"]["p95"]

        for name in ("unstable-vs-patch", "unstable-vs-sigma"):
            r = await c.get(f"/v1/studies/{study['id']}/figures/{name}.png")
            assert r.status_code == 200 and r.content.startswith(b"\x89PNG\r\n\x1a\n")
        r = await c.get(f"/v1/studies/{study['id']}/figures/nope.png")
        assert r.status_code == 404
        assert r.json()["detail"] == "no figure 'nope'; available: unstable-vs-patch, unstable-vs-sigma"


async def test_a_key_sees_only_its_own_studies(api: Api) -> None:
    async with api.client() as alice, api.client(api.other_key) as bob:
        sid = (await alice.post("/v1/studies", json=tiny())).json()["id"]
        for method, path in [
            ("GET", f"/v1/studies/{sid}"),
            ("DELETE", f"/v1/studies/{sid}"),
            ("GET", f"/v1/studies/{sid}/result"),
            ("GET", f"/v1/studies/{sid}/result.csv"),
            ("GET", f"/v1/studies/{sid}/events"),
        ]:
            r = await bob.request(method, path)
            assert r.status_code == 404, (method, path)
            assert r.json() == {"detail": f"no study {sid!r} for this API key"}
        assert (await bob.get("/v1/studies")).json() == {"data": [], "next_cursor": None}
        assert [s["id"] for s in (await alice.get("/v1/studies")).json()["data"]] == [sid]


async def test_result_is_409_while_running_and_cancel_keeps_finished_points(api: Api) -> None:
    body = {**BODY, "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0, 3.0, 4.0, 5.0]}, "samples": 20480}
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json=body)).json()["id"]
        r = await c.get(f"/v1/studies/{sid}/result")
        assert r.status_code == 409
        assert r.json()["detail"].startswith(f"study {sid} is ")
        assert r.json()["detail"].endswith("results are available when it has ended")
        while (await c.get(f"/v1/studies/{sid}")).json()["points"]["done"] < 1:
            await asyncio.sleep(0.02)
        r = await c.delete(f"/v1/studies/{sid}")
        assert r.status_code == 200
        assert r.json()["status"] == "cancelled"
        await asyncio.sleep(0.2)
        before = (await c.get(f"/v1/studies/{sid}")).json()
        await asyncio.sleep(1.0)
        after = (await c.get(f"/v1/studies/{sid}")).json()
        assert after == before
        assert after["status"] == "cancelled" and 1 <= after["points"]["done"] < 4
        result = (await c.get(f"/v1/studies/{sid}/result")).json()
        assert len(result["points"]) == after["points"]["done"]
        first = {**body, "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]}}
        assert_points_equal_library(first, {"points": result["points"][:1]})
        assert (await c.delete(f"/v1/studies/{sid}")).json()["status"] == "cancelled"


async def test_a_cancelled_study_says_how_far_the_running_point_got(api: Api) -> None:
    n = 64 * 1024
    body = {**BODY, "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0, 4.0]}, "samples": n}
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json=body)).json()["id"]
        while (await c.get(f"/v1/studies/{sid}")).json()["progress"]["done"] < 3 * 1024:
            await asyncio.sleep(0.02)
        cancelled = (await c.delete(f"/v1/studies/{sid}")).json()
        assert cancelled["status"] == "cancelled" and cancelled["points"]["done"] == 0
        done = cancelled["progress"]["done"]
        assert 3 * 1024 <= done < n and done % 1024 == 0
        partial = {"index": 0, "mu": 0.3, "sigma_mpa": 300.0, "patch_mm": 2.0, "correlation_mm": None}
        assert cancelled["partial_points"] == [{**partial, "samples": {"done": done, "total": n}}]
        await asyncio.sleep(0.5)  # chunks that return after the cancellation are not stored
        status = (await c.get(f"/v1/studies/{sid}")).json()
        assert status["partial_points"] == cancelled["partial_points"] and status["progress"]["done"] == done
        listed = (await c.get("/v1/studies")).json()["data"]
        assert [s["partial_points"] for s in listed if s["id"] == sid] == [cancelled["partial_points"]]
        result = (await c.get(f"/v1/studies/{sid}/result")).json()
        assert result == {"points": [], "partial_points": cancelled["partial_points"]}


async def test_a_succeeded_study_has_no_partial_points(api: Api) -> None:
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json=tiny())).json()["id"]
        status = await wait_status(c, sid, ("succeeded",))
        assert status["partial_points"] == []
        assert (await c.get(f"/v1/studies/{sid}/result")).json()["partial_points"] == []


async def test_a_finished_study_cannot_be_cancelled(api: Api) -> None:
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json=tiny())).json()["id"]
        await wait_status(c, sid, ("succeeded",))
        r = await c.delete(f"/v1/studies/{sid}")
        assert r.status_code == 409
        assert r.json() == {"detail": f"study {sid} has already succeeded; nothing to cancel"}


async def test_a_study_without_equilibrium_is_refused_at_submission_with_the_core_message(api: Api) -> None:
    body = {**tiny(), "params": {**SMALL, "support_displacement_m": -1e-3}}
    async with api.client() as c:
        r = await c.post("/v1/studies", json=body)
        assert r.status_code == 422, r.text
        [error] = r.json()["detail"]
        assert error["loc"] == ["body"]
        no_contact = "the model has no answer for this request: no consistent contact at mu = 0.3"
        assert error["msg"].startswith(no_contact)
        assert (await c.get("/v1/studies")).json()["data"] == []


async def test_pagination_newest_first_and_status_filter(api: Api) -> None:
    async with api.client() as c:
        ids = [(await c.post("/v1/studies", json=tiny(seed))).json()["id"] for seed in range(5)]
        for sid in ids:
            await wait_status(c, sid, ("succeeded",))
        seen, cursor = [], None
        while True:
            params: dict[str, Any] = {"limit": 2} | ({"cursor": cursor} if cursor else {})
            page = (await c.get("/v1/studies", params=params)).json()
            assert len(page["data"]) <= 2
            seen += [s["id"] for s in page["data"]]
            cursor = page["next_cursor"]
            if cursor is None:
                break
        assert seen == ids[::-1]
        assert len((await c.get("/v1/studies", params={"status": "succeeded"})).json()["data"]) == 5
        assert (await c.get("/v1/studies", params={"status": "running"})).json()["data"] == []
        r = await c.get("/v1/studies", params={"cursor": "abc"})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["query", "cursor"]
        r = await c.get("/v1/studies", params={"status": "done"})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "status"]


async def test_idempotency_key(api: Api) -> None:
    async with api.client() as c, api.client(api.other_key) as bob:
        h = {"Idempotency-Key": "campaign-1"}
        first = await c.post("/v1/studies", json=tiny(1), headers=h)
        again = await c.post("/v1/studies", json=tiny(1), headers=h)
        assert first.status_code == again.status_code == 202
        assert again.json()["id"] == first.json()["id"]
        assert again.headers["location"] == first.headers["location"]
        r = await c.post("/v1/studies", json=tiny(2), headers=h)
        assert r.status_code == 422
        err = r.json()["detail"][0]
        assert err["loc"] == ["header", "Idempotency-Key"]
        assert err["msg"].startswith("Idempotency-Key 'campaign-1' was already used with a different request body")
        other = await bob.post("/v1/studies", json=tiny(1), headers=h)
        assert other.status_code == 202 and other.json()["id"] != first.json()["id"]
        assert len((await c.get("/v1/studies")).json()["data"]) == 1


@pytest.mark.parametrize(
    ("change", "loc", "msg"),
    [
        ({"grid": {"mu": [-0.1], "sigma_mpa": [1.0], "patch_mm": [1.0]}}, ["body", "grid", "mu", 0], "greater than"),
        ({"params": {"bogus": 1.0}}, ["body", "params", "bogus"], "bogus: unknown parameter; known: disc_mass_kg"),
        (
            {"params": {"nx": 1}},
            ["body", "params", "nx"],
            "nx: number of springs must be a whole number >= 2 and <= 100000, got 1",
        ),
        ({"preset": "nope"}, ["body", "preset"], "preset: unknown preset 'nope'; known: paper, paper-as-printed"),
        (
            {"grid": {"mu": [0.3], "sigma_mpa": [2000.0], "patch_mm": [2.0]}},
            ["body", "grid", "sigma_mpa"],
            "sigma_pa: E0 - 3 sigma = -3000 MPa is negative",
        ),
        ({"samples": 0}, ["body", "samples"], "greater than or equal to 1"),
        ({"seed": -1}, ["body", "seed"], "greater than or equal to 0"),
        ({"extra": 1}, ["body", "extra"], "Extra inputs are not permitted"),
        ({"grid": {"mu": [0.3, 0.3], "sigma_mpa": [1.0], "patch_mm": [1.0]}}, ["body", "grid", "mu"], "distinct"),
    ],
)
async def test_validation_errors_name_the_field(api: Api, change: dict[str, Any], loc: list[Any], msg: str) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json={**tiny(), **change})
    assert r.status_code == 422, r.text
    err = r.json()["detail"][0]
    assert err["loc"] == loc
    assert msg in err["msg"]


@pytest.fixture
async def limited(tmp_path: Path) -> AsyncIterator[Api]:
    settings = Settings(
        database_url=sqlite_url(tmp_path),
        runner="inline",
        max_samples_per_point=3000,
        max_grid_points=2,
        max_total_samples=4000,
        max_body_bytes=2048,
        max_running_per_key=1,
        retry_after_s=7,
        max_sweep_points=5,
        max_cells=1000,
    )
    async with running_api(settings) as a:
        yield a


async def test_limits_have_clear_errors(limited: Api) -> None:
    async with limited.client() as c:

        async def post(**change: Any) -> Any:
            r = await c.post("/v1/studies", json={**tiny(), **change})
            assert r.status_code == 422, r.text
            return r.json()["detail"][0]

        err = await post(samples=3001)
        assert err["loc"] == ["body", "samples"]
        assert err["msg"] == "3001 samples per grid point exceeds the limit of 3000 (SQUEAL_MAX_SAMPLES_PER_POINT)"
        err = await post(grid={"mu": [0.1, 0.2, 0.3], "sigma_mpa": [1.0], "patch_mm": [1.0]})
        assert err["loc"] == ["body", "grid"]
        assert err["msg"] == "the grid has 3 x 1 x 1 = 3 points; the limit is 2 (SQUEAL_MAX_GRID_POINTS)"
        err = await post(grid={"mu": [0.1, 0.2], "sigma_mpa": [1.0], "patch_mm": [1.0]}, samples=2500)
        assert err["msg"] == (
            "2 grid points x 2500 samples = 5000 samples exceeds the limit of 4000 per study (SQUEAL_MAX_TOTAL_SAMPLES)"
        )
        err = await post(params={"nx": 100, "nz": 20})
        assert err["loc"] == ["body", "params", "nx"]
        assert err["msg"] == "nx * nz = 100 * 20 = 2000 springs exceeds the limit of 1000 (SQUEAL_MAX_CELLS)"

        r = await c.post("/v1/studies", content=b"{" + b" " * 3000 + b"}", headers={"content-type": "application/json"})
        assert r.status_code == 413
        assert r.json() == {"detail": "request body exceeds 2048 bytes (SQUEAL_MAX_BODY_BYTES)"}

        long_body = {**tiny(), "samples": 3000}
        first = await c.post("/v1/studies", json=long_body)
        assert first.status_code == 202
        r = await c.post("/v1/studies", json=tiny(1))
        if r.status_code != 429:  # the first study finished already; start a longer one
            pytest.fail(f"expected 429 while {first.json()['id']} is unfinished, got {r.status_code}")
        assert r.headers["retry-after"] == "7"
        assert r.json()["detail"].startswith("this key already has 1 unfinished studies (limit 1")

        r = await c.post("/v1/sweeps", json={"mu_start": 0.1, "mu_stop": 0.9, "mu_step": 0.1})
        assert r.status_code == 422
        assert r.json()["detail"][0]["msg"] == (
            "the sweep has 9 friction coefficients; the limit is 5 (SQUEAL_MAX_SWEEP_POINTS)"
        )


async def test_analyses_equal_the_library(api: Api, tmp_path: Path) -> None:
    params = make_params("paper", SMALL)
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.31})
        assert r.status_code == 200, r.text
        assert r.json() == analyse(params, mu=0.31).to_dict()

        field = {"sigma_mpa": 250.0, "patch_mm": 2.5, "seed": 9}
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.31, "field": field})
        E = sample_cell_modulus(params, 250.0 * 1e6, 2.5 * 1e-3, np.random.default_rng(np.random.SeedSequence(9)))
        assert r.json() == analyse(params, mu=0.31, modulus_pa=E).to_dict()

        buf = io.BytesIO()
        np.save(buf, E)
        files = {"field": ("field.npy", buf.getvalue(), "application/octet-stream")}
        r = await c.post(
            "/v1/analyses/upload", data={"request": '{"params": {"nx": 30, "nz": 20}, "mu": 0.31}'}, files=files
        )
        assert r.status_code == 200, r.text
        assert r.json() == analyse(params, mu=0.31, modulus_pa=E).to_dict()

        csv_text = "\n".join(",".join(repr(float(v)) for v in row) for row in E[:5])
        files = {"field": ("field.csv", csv_text.encode(), "text/csv")}
        r = await c.post("/v1/analyses/upload", data={"request": '{"params": {"nx": 30, "nz": 20}}'}, files=files)
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["body", "field"]
        assert r.json()["detail"][0]["msg"].startswith("field has shape (5, 30), expected (nz, nx) = (20, 30)")

        r = await c.post("/v1/analyses", json={"params": {**SMALL, "support_displacement_m": -1e-3}})
        assert r.status_code == 422
        assert r.json()["detail"][0]["msg"].startswith("the model has no answer for this request: no")

        r = await c.post("/v1/analyses", json={"mu": 0.3, "field": {"sigma_mpa": 5000.0, "patch_mm": 2.0}})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["body", "field", "sigma_mpa"]


async def test_sweep_equals_the_library(api: Api) -> None:
    params = make_params("paper", SMALL)
    async with api.client() as c:
        r = await c.post("/v1/sweeps", json={"params": SMALL, "mu_start": 0.1, "mu_stop": 0.5, "mu_step": 0.05})
        assert r.status_code == 200, r.text
        assert r.json() == sweep(params, mu_grid(0.1, 0.5, 0.05)).to_dict()
        r = await c.post("/v1/sweeps", json={"mu_start": 0.5, "mu_stop": 0.1, "mu_step": 0.05})
        assert r.status_code == 422
        assert r.json()["detail"][0] == {
            "loc": ["body", "mu_stop"],
            "msg": "mu_stop: must be >= mu_start (0.5), got 0.1",
            "type": "value_error",
        }


async def test_health_readiness_and_metrics(api: Api) -> None:
    async with api.client() as c:
        assert (await c.get("/healthz")).json() == {"status": "ok", "checks": {}}
        assert (await c.get("/readyz")).json() == {"status": "ok", "checks": {"database": "ok", "executor": "ok"}}
        sid = (await c.post("/v1/studies", json=tiny())).json()["id"]
        await wait_status(c, sid, ("succeeded",))
        text = (await c.get("/metrics")).text
        assert 'squeal_jobs{status="succeeded"} 1.0' in text
        assert 'squeal_jobs{status="running"} 0.0' in text
        assert "squeal_samples_total 2.0" in text
        assert "squeal_samples_per_second" in text
        assert 'squeal_http_request_duration_seconds_count{method="POST",route="/v1/studies",status="202"} 1.0' in text


async def test_sse_follows_a_study_to_its_end(api: Api) -> None:
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json={**BODY, "samples": 2048})).json()["id"]
        r = await c.get(f"/v1/studies/{sid}/events")
        assert r.headers["content-type"].startswith("text/event-stream")
    events = [block for block in r.text.split("\n\n") if block.startswith("event:")]
    names = [e.splitlines()[0] for e in events]
    assert names[-1] == "event: end" and set(names[:-1]) <= {"event: progress"}
    assert '"status":"succeeded"' in events[-1]


def test_keys_create_prints_the_key_last_and_stores_a_hash(tmp_path: Path) -> None:
    url = sqlite_url(tmp_path)
    out = subprocess.run(
        [str(Path(os.sys.executable).parent / "squeal-service"), "keys", "create", "--name", "ci"],
        env={**os.environ, "SQUEAL_DATABASE_URL": url},
        capture_output=True,
        text=True,
        check=True,
    )
    key = out.stdout.strip().splitlines()[-1]
    assert key.startswith("sq_") and len(key) > 40 and " " not in key
    engine = make_engine(url)
    with make_sessionmaker(engine)() as s:
        rows = list(s.scalars(select(ApiKey)))
    engine.dispose()
    assert [r.name for r in rows] == ["ci"]
    assert key not in (rows[0].key_hash, rows[0].prefix) and len(rows[0].key_hash) == 64
    bad = subprocess.run(
        [str(Path(os.sys.executable).parent / "squeal-service"), "keys", "create", "--name", "x"],
        env={**os.environ, "SQUEAL_DATABASE_URL": "mysql://nope"},
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2
    assert bad.stderr.startswith("squeal-service: error: SQUEAL_DATABASE_URL 'mysql://nope': unsupported database")
