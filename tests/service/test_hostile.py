"""Hostile input on the ASGI transport: every bad request is a 4xx naming the problem, never a 500."""

from __future__ import annotations

import asyncio
import sys
import threading
from pathlib import Path
from typing import Any

import pytest

from service import Settings
from service.jobs.manager import _Rate

from .conftest import SMALL, Api, running_api, sqlite_url

pytestmark = pytest.mark.service

STUDY: dict[str, Any] = {
    "params": SMALL,
    "grid": {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]},
    "samples": 2,
    "seed": 0,
}
JSON = {"Content-Type": "application/json"}


def _locs(body: dict[str, Any]) -> list[list[Any]]:
    assert isinstance(body["detail"], list), body
    return [e["loc"] for e in body["detail"]]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
async def test_non_finite_numbers_are_422_naming_the_field(api: Api, literal: str) -> None:
    async with api.client() as c:
        cases = [
            ("/v1/analyses", f'{{"mu": {literal}}}', ["body", "mu"]),
            ("/v1/analyses", f'{{"mu": 0.3, "tolerance": {literal}}}', ["body", "tolerance"]),
            ("/v1/analyses", f'{{"params": {{"disc_mass_kg": {literal}}}}}', ["body", "params", "disc_mass_kg"]),
            ("/v1/sweeps", f'{{"mu_start": 0, "mu_stop": {literal}, "mu_step": 0.1}}', ["body", "mu_stop"]),
            (
                "/v1/studies",
                f'{{"grid": {{"mu": [{literal}], "sigma_mpa": [1], "patch_mm": [1]}}, "samples": 1, "seed": 0}}',
                ["body", "grid", "mu", 0],
            ),
        ]
        for path, content, loc in cases:
            r = await c.post(path, content=content, headers=JSON)
            assert r.status_code == 422, (path, content, r.text)
            assert any(got[: len(loc)] == loc for got in _locs(r.json())), (loc, r.json())
            assert "finite" in r.text or "number" in r.text, r.text


@pytest.mark.parametrize(
    ("change", "loc"),
    [
        ({"samples": "1024"}, ["body", "samples"]),
        ({"samples": True}, ["body", "samples"]),
        ({"samples": 2.0}, ["body", "samples"]),
        ({"seed": "7"}, ["body", "seed"]),
        ({"seed": False}, ["body", "seed"]),
        ({"grid": {"mu": [False], "sigma_mpa": [100.0], "patch_mm": [3.0]}}, ["body", "grid", "mu", 0]),
        ({"grid": {"mu": ["0.3"], "sigma_mpa": [100.0], "patch_mm": [3.0]}}, ["body", "grid", "mu", 0]),
        ({"tolerance": True}, ["body", "tolerance"]),
        ({"params": {"nx": True}}, ["body", "params", "nx"]),
        ({"params": {"nx": "30"}}, ["body", "params", "nx"]),
        ({"preset": 1}, ["body", "preset"]),
    ],
)
async def test_strict_types_no_coercion(api: Api, change: dict[str, Any], loc: list[Any]) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json={**STUDY, **change})
        assert r.status_code == 422, r.text
        assert any(got[: len(loc)] == loc for got in _locs(r.json())), r.json()


async def test_booleans_are_not_numbers_on_the_sync_endpoints(api: Api) -> None:
    async with api.client() as c:
        for path, body, loc in [
            ("/v1/analyses", {"mu": True}, ["body", "mu"]),
            ("/v1/analyses", {"field": {"sigma_mpa": True, "patch_mm": 3.0}}, ["body", "field", "sigma_mpa"]),
            ("/v1/analyses", {"field": {"sigma_mpa": 100.0, "patch_mm": 3.0, "seed": "1"}}, ["body", "field", "seed"]),
            ("/v1/sweeps", {"mu_start": False, "mu_stop": 0.5, "mu_step": 0.1}, ["body", "mu_start"]),
        ]:
            r = await c.post(path, json=body)
            assert r.status_code == 422, (path, body, r.text)
            assert any(got[: len(loc)] == loc for got in _locs(r.json())), r.json()


async def test_integral_floats_stay_numbers(api: Api) -> None:
    """Strictness rejects strings and booleans, not JSON integers where a float is expected."""
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"mu": 0, "params": SMALL})
        assert r.status_code == 200, r.text


async def test_empty_idempotency_key_is_422(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json=STUDY, headers={"Idempotency-Key": ""})
        assert r.status_code == 422, r.text
        assert ["header", "idempotency-key"] in [[str(x).lower() for x in loc] for loc in _locs(r.json())]


@pytest.mark.parametrize("cursor", ["9223372036854775808", "2147483648", "99999999999999999999"])
async def test_out_of_range_cursor_is_422(api: Api, cursor: str) -> None:
    async with api.client() as c:
        r = await c.get("/v1/studies", params={"cursor": cursor})
        assert r.status_code == 422, r.text
        assert _locs(r.json()) == [["query", "cursor"]]
        assert "less than or equal to 2147483647" in r.json()["detail"][0]["msg"]


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/v1/analyses", {"mu": 0.3, "params": {**SMALL, "disc_mass_kg": 1e-300}}),
        ("/v1/sweeps", {"mu_start": 0.1, "mu_stop": 0.3, "mu_step": 0.1, "params": {**SMALL, "disc_mass_kg": 1e-300}}),
        ("/v1/studies", {**STUDY, "params": {**SMALL, "disc_mass_kg": 1e-300}}),
    ],
)
async def test_values_that_break_the_numerics_are_422_at_submission(api: Api, path: str, body: dict[str, Any]) -> None:
    async with api.client() as c:
        r = await c.post(path, json=body)
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert detail[0]["loc"][0] == "body", detail
        assert detail[0]["msg"], detail


def test_sample_rate_window_is_thread_safe() -> None:
    """``/metrics`` reads the rate on a thread while the event loop adds to it."""
    rate = _Rate(window_s=60.0)
    errors: list[BaseException] = []
    stop = threading.Event()
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)

    def add() -> None:
        # bounded: every read sums the whole window, so an unbounded writer makes the reads quadratic
        for _ in range(50_000):
            if stop.is_set():
                return
            rate.add(1)

    def read() -> None:
        try:
            for _ in range(1000):
                rate.per_second()
        except BaseException as exc:
            errors.append(exc)

    try:
        writer = threading.Thread(target=add)
        writer.start()
        for _ in range(5):  # preload so that reads iterate a long window
            rate.add(1)
        reader = threading.Thread(target=read)
        reader.start()
        reader.join()
        stop.set()
        writer.join()
    finally:
        sys.setswitchinterval(old)
    assert errors == []


async def test_metrics_under_concurrent_load_never_500(api: Api) -> None:
    async with api.client() as c:
        manager = api.app.state.manager

        async def feed() -> None:
            for _ in range(20000):
                manager.rate.add(1)
                if _ % 200 == 0:
                    await asyncio.sleep(0)

        results = await asyncio.gather(feed(), *(c.get("/metrics") for _ in range(30)))
        assert all(r.status_code == 200 for r in results[1:]), [r.status_code for r in results[1:]]


async def test_interactive_docs_load_nothing_from_the_internet(api: Api) -> None:
    import re

    async with api.client(auth=False) as c:
        r = await c.get("/docs")
        assert r.status_code == 200
        urls = re.findall(r"""(?:src|href)=["']([^"']+)["']""", r.text) + re.findall(r"url: ?'([^']+)'", r.text)
        assert urls, r.text
        for url in urls:
            assert url.startswith("/"), f"/docs loads {url} from elsewhere"
            assert (await c.get(url)).status_code == 200, url


async def test_the_work_of_a_request_is_limited_by_its_real_cost(api: Api) -> None:
    async with api.client() as c:
        # Within every single limit, but 2001 points x 1e6 cells: it once drove a worker to 23.6 GB.
        body = {
            "mu_start": 0,
            "mu_stop": 1,
            "mu_step": 0.0005,
            "params": {"nx": 1000, "nz": 1000},
            "field": {"sigma_mpa": 300, "patch_mm": 0.1, "seed": 1},
        }
        r = await c.post("/v1/sweeps", json=body)
        assert r.status_code == 422, r.text
        [error] = r.json()["detail"]
        assert error["loc"] == ["body", "mu_step"]
        assert "2001 friction coefficients x 1000000 cells" in error["msg"] and "SQUEAL_MAX_SWEEP_COST" in error["msg"]
        study = {**STUDY, "params": {"nx": 1000, "nz": 1000}, "samples": 1_000_000}
        r = await c.post("/v1/studies", json=study)
        assert r.status_code == 422, r.text
        assert "SQUEAL_MAX_STUDY_COST" in r.json()["detail"][0]["msg"]


async def test_openapi_tells_the_truth(api: Api) -> None:
    async with api.client(auth=False) as c:
        doc = (await c.get("/openapi.json")).json()
    schemas = doc["components"]["schemas"]
    assert set(schemas["StudyCreate"]["properties"]["preset"]["enum"]) == {"paper", "paper-as-printed"}
    figure = doc["paths"]["/v1/studies/{study_id}/figures/{name}.png"]["get"]
    [name] = [p for p in figure["parameters"] if p["name"] == "name"]
    assert name["schema"]["enum"] == ["unstable-vs-patch", "unstable-vs-sigma"]
    for path, item in doc["paths"].items():
        for method, op in item.items():
            if "requestBody" in op:
                assert "400" in op["responses"], (method, path)
    events = doc["paths"]["/v1/studies/{study_id}/events"]["get"]["responses"]["200"]
    for name in ("progress", "end", "stopping"):
        assert f"`{name}`" in events["description"], events


async def test_405_names_every_allowed_method(api: Api) -> None:
    async with api.client() as c:
        r = await c.put("/v1/studies/abc")
        assert r.status_code == 405
        assert set(r.headers["allow"].replace(" ", "").split(",")) >= {"GET", "DELETE"}
        r = await c.delete("/v1/studies")
        assert r.status_code == 405
        assert set(r.headers["allow"].replace(" ", "").split(",")) >= {"GET", "POST"}


async def test_a_patch_size_that_underflows_is_rejected_in_millimetres(api: Api) -> None:
    async with api.client() as c:
        grid = {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [1e-321]}
        r = await c.post("/v1/studies", json={**STUDY, "grid": grid})
        assert r.status_code == 422, r.text
        [error] = r.json()["detail"]
        assert error["loc"] == ["body", "grid", "patch_mm", 0]
        assert "mm" in error["msg"] and "0 m" in error["msg"], error
        r = await c.post("/v1/analyses", json={"field": {"sigma_mpa": 100.0, "patch_mm": 1e-321}})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "field", "patch_mm"]


async def test_synchronous_requests_have_a_concurrency_cap_and_a_time_limit(tmp_path: Path) -> None:
    import time

    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_sync_requests=1, sync_timeout_s=60)
    async with running_api(settings) as api, api.client() as c:
        sync = api.app.state.manager.sync
        busy = asyncio.create_task(sync.run(time.sleep, 2.0))  # one synchronous request computing
        while sync.running == 0:
            await asyncio.sleep(0.01)
        r = await c.post("/v1/sweeps", json={"mu_start": 0.1, "mu_stop": 0.5, "mu_step": 0.1, "params": SMALL})
        assert r.status_code == 429, r.text
        assert "SQUEAL_MAX_SYNC_REQUESTS" in r.json()["detail"] and r.headers["retry-after"]
        await busy
        assert (await c.post("/v1/analyses", json={"mu": 0.3, "params": SMALL})).status_code == 200
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", sync_timeout_s=1e-4)
    async with running_api(settings) as api, api.client() as c:
        r = await c.post("/v1/sweeps", json={"mu_start": 0.0, "mu_stop": 1.0, "mu_step": 0.0025})
        assert r.status_code == 504, r.text
        assert "SQUEAL_SYNC_TIMEOUT_S" in r.json()["detail"]
        while api.app.state.manager.sync.running:  # the slot is free once the dropped work has stopped
            await asyncio.sleep(0.05)
        # and it stopped before its end: dropped before it started, or stopped by its stop token
        assert api.app.state.manager.sync.stopped == {"disconnected": 0, "timeout": 1}
        assert api.app.state.manager.sync.abandoned == {"disconnected": 0, "timeout": 1}
