"""Studies over correlated fields through the service (spec section 11), and pad geometry parameters."""

from __future__ import annotations

import csv
import io
from typing import Any

import pytest

from squeal_model import StudyPoint, make_params, run_study

from .conftest import SMALL, Api, wait_status

pytestmark = pytest.mark.service

GRID: dict[str, Any] = {
    "mu": [0.3],
    "sigma_mpa": [500.0],
    "correlation_mm": [1.0, 4.0],
    "kernel": "exponential",
    "marginal": "lognormal",
}
BODY: dict[str, Any] = {"params": SMALL, "grid": GRID, "samples": 70, "seed": 5}


async def test_a_grid_over_correlation_lengths_equals_the_library(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json=BODY)
        assert r.status_code == 202, r.text
        study = r.json()
        assert study["grid"] == {**GRID, "patch_mm": None, "field_tolerance": 0.0}
        done = await wait_status(c, study["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        result = (await c.get(f"/v1/studies/{study['id']}/result")).json()
        params = make_params("paper", SMALL)
        assert [p["correlation_mm"] for p in result["points"]] == [1.0, 4.0]
        for point in result["points"]:
            assert (point["patch_mm"], point["kernel"], point["marginal"]) == (None, "exponential", "lognormal")
            want = run_study(
                params,
                StudyPoint(
                    mu=0.3,
                    sigma_pa=500e6,
                    kernel="exponential",
                    correlation_m=point["correlation_mm"] * 1e-3,
                    marginal="lognormal",
                    n_samples=70,
                    seed=5,
                ),
            ).to_dict()
            coords = ("mu", "sigma_mpa", "patch_mm", "correlation_mm", "kernel", "marginal")
            assert {k: v for k, v in point.items() if k not in coords} == want
        r = await c.get(f"/v1/studies/{study['id']}/result.csv")
        rows = list(csv.DictReader(io.StringIO(r.text)))
        assert [(row["patch_mm"], row["correlation_mm"], row["kernel"], row["marginal"]) for row in rows] == [
            ("", "1.0", "exponential", "lognormal"),
            ("", "4.0", "exponential", "lognormal"),
        ]
        for name in ("unstable-vs-patch", "unstable-vs-sigma"):
            r = await c.get(f"/v1/studies/{study['id']}/figures/{name}.png")
            assert r.status_code == 200 and r.content.startswith(b"\x89PNG")


@pytest.mark.parametrize(
    ("grid", "loc", "text"),
    [
        ({**GRID, "patch_mm": [1.0]}, ["body", "grid"], "give patch_mm"),
        ({"mu": [0.3], "sigma_mpa": [1.0]}, ["body", "grid"], "give patch_mm"),
        ({**GRID, "kernel": None}, ["body", "grid"], "needs a kernel"),
        (
            {"mu": [0.3], "sigma_mpa": [1.0], "patch_mm": [1.0], "marginal": "lognormal"},
            ["body", "grid"],
            "truncnormal",
        ),
        ({**GRID, "kernel": "cubic"}, ["body", "grid", "kernel"], "exponential"),
        ({**GRID, "correlation_mm": [-1.0]}, ["body", "grid", "correlation_mm", 0], "greater than"),
        ({**GRID, "correlation_mm": [1.0, 1.0]}, ["body", "grid", "correlation_mm"], "distinct"),
        (
            {**GRID, "marginal": "truncnormal", "sigma_mpa": [1500.0]},
            ["body", "grid", "sigma_mpa"],
            "lognormal marginal",
        ),
    ],
)
async def test_bad_correlated_grids_are_422_naming_the_field(
    api: Api, grid: dict[str, Any], loc: list[Any], text: str
) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json={**BODY, "grid": grid})
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert any(d["loc"][: len(loc)] == loc and text in d["msg"] for d in detail), detail


async def test_geometry_parameters_in_requests(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"params": {**SMALL, "chamfer_leading_m": 3e-3}, "mu": 0.3})
        assert r.status_code == 200, r.text
        plain = (await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3})).json()
        assert r.json()["contact_length_m"] < plain["contact_length_m"]
        r = await c.post("/v1/analyses", json={"params": {**SMALL, "slot_width_m": -1e-3}, "mu": 0.3})
        assert r.status_code == 422
        assert "slot_width_m" in r.text


async def test_analysis_with_a_correlated_field_is_sample_zero(api: Api) -> None:
    from squeal_model import analyse
    from squeal_model.correlated import CorrelatedSampler

    field = {"sigma_mpa": 700.0, "kernel": "squared-exponential", "correlation_mm": 2.0, "seed": 3}
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": field})
        assert r.status_code == 200, r.text
        params = make_params("paper", SMALL)
        E = CorrelatedSampler(params, 700e6, "squared-exponential", 2e-3).cells(3, 0, 1)[0]
        want = analyse(params, mu=0.3, modulus_pa=E).to_dict()
        assert r.json()["modes"][0]["frequency_hz"] == want["modes"][0]["frequency_hz"]
        assert r.json()["max_pressure_pa"] == want["max_pressure_pa"]
        for bad in ({**field, "patch_mm": 1.0}, {"sigma_mpa": 1.0, "kernel": "exponential"}, {"sigma_mpa": 1.0}):
            r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": bad})
            assert r.status_code == 422 and "give patch_mm, or kernel and correlation_mm" in r.text, r.text
