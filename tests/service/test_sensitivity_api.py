"""``POST /v1/sensitivity`` (spec section 13): the library's result, errors naming the field, the limits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from service import Settings
from squeal_model import make_params, sample_cell_modulus, sensitivity

from .conftest import SMALL, Api, assert_points_equal_library, reference_point, running_api, sqlite_url, wait_status

pytestmark = pytest.mark.service

KEYS = ["mu", "quantity", "pair", "value", "column_sensitivity_per_pa", "active"]


async def test_sensitivity_equals_the_library(api: Api) -> None:
    params = make_params("paper", SMALL)
    async with api.client() as c:
        r = await c.post("/v1/sensitivity", json={"params": SMALL, "mu": 0.3})
        assert r.status_code == 200, r.text
        assert list(r.json()) == KEYS
        assert r.json() == sensitivity(params, mu=0.3).to_dict()

        damped = {**SMALL, "disc_damping_ratio": 0.01, "tilt_damping_ratio": 0.002}
        field = {"sigma_mpa": 250.0, "patch_mm": 2.5, "seed": 9}
        body = {"params": damped, "mu": 0.2, "field": field, "pair": ["pad_translation", "pad_tilt"]}
        r = await c.post("/v1/sensitivity", json=body)
        assert r.status_code == 200, r.text
        p = make_params("paper", damped)
        E = sample_cell_modulus(p, 250.0 * 1e6, 2.5 * 1e-3, np.random.default_rng(np.random.SeedSequence(9)))
        assert r.json() == sensitivity(p, mu=0.2, modulus_pa=E, pair=("pad_translation", "pad_tilt")).to_dict()


async def test_sensitivity_errors_name_the_field(api: Api) -> None:
    async with api.client() as c:

        async def error(body: dict[str, object]) -> dict[str, object]:
            r = await c.post("/v1/sensitivity", json={"params": SMALL, **body})
            assert r.status_code == 422, r.text
            return r.json()["detail"][0]

        assert (await error({}))["loc"] == ["body", "mu"]
        assert (await error({"mu": 0.3, "pair": ["disc", "brake"]}))["loc"][:2] == ["body", "pair"]
        assert (await error({"mu": 0.3, "pair": ["disc"]}))["loc"][:2] == ["body", "pair"]
        same = await error({"mu": 0.3, "pair": ["disc", "disc"]})
        assert same["loc"] == ["body", "pair"]
        assert same["msg"].startswith("pair: must be two different mode names")
        ratio = await error({"mu": 0.3, "params": {**SMALL, "pad_damping_ratio": 1.0}})
        assert ratio["loc"] == ["body", "params", "pad_damping_ratio"]
        assert "[0, 1)" in ratio["msg"]
        lift = await error({"mu": 0.3, "params": {**SMALL, "support_displacement_m": -1e-3}})
        assert lift["msg"].startswith("the model has no answer for this request")
    async with api.client(auth=False) as c:
        assert (await c.post("/v1/sensitivity", json={"mu": 0.3})).status_code == 401


async def test_sensitivity_has_the_sweeps_limits(tmp_path: Path) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_sweep_points=5, max_cells=1000)
    async with running_api(settings) as api, api.client() as c:
        r = await c.post("/v1/sensitivity", json={"params": {"nx": 20, "nz": 10}, "mu": 0.3})
        assert r.status_code == 422
        assert r.json()["detail"][0]["loc"] == ["body", "pair"]
        assert "the limit is 5 (SQUEAL_MAX_SWEEP_POINTS): give the pair" in r.json()["detail"][0]["msg"]
        r = await c.post(
            "/v1/sensitivity", json={"params": {"nx": 20, "nz": 10}, "mu": 0.3, "pair": ["disc", "pad_tilt"]}
        )
        assert r.status_code == 200, r.text
        r = await c.post(
            "/v1/sensitivity", json={"params": {"nx": 100, "nz": 20}, "mu": 0.3, "pair": ["disc", "pad_tilt"]}
        )
        assert r.status_code == 422
        assert r.json()["detail"][0]["msg"].endswith("exceeds the limit of 1000 (SQUEAL_MAX_CELLS)")


async def test_a_damped_study_equals_the_library(api: Api) -> None:
    """Damping ratios are model parameters: a study takes them in ``params`` like any other (spec section 10)."""
    damped = {**SMALL, "disc_damping_ratio": 0.01, "pad_damping_ratio": 0.004}
    body = {"params": damped, "grid": {"mu": [0.2, 0.3], "sigma_mpa": [200.0], "patch_mm": [2.0]}, "samples": 30}
    body["seed"] = 5
    async with api.client() as c:
        r = await c.post("/v1/studies", json=body)
        assert r.status_code == 202, r.text
        done = await wait_status(c, r.json()["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        result = (await c.get(f"/v1/studies/{done['id']}/result")).json()
    assert_points_equal_library(body, result)
    undamped = reference_point(make_params("paper", SMALL), 0.2, 200.0, 2.0, 30, 5)
    assert result["points"][0]["unstable"] > undamped["unstable"]  # the paradox: slow growth below the window
