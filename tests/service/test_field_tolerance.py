"""``field_tolerance`` through the service (spec section 11, amendment of 2026-12-18).

A study or an analysis with a tolerance gives the library's result and names the tolerance and
the covariance bound (JSON and CSV); a bad tolerance is a 422 naming the field.
"""

from __future__ import annotations

import csv
import io
from typing import Any

import pytest

from squeal_model import StudyPoint, analyse, make_params, run_study
from squeal_model.field_source import CorrelatedField

from .conftest import SMALL, Api, wait_status

pytestmark = pytest.mark.service

GRID: dict[str, Any] = {
    "mu": [0.3],
    "sigma_mpa": [500.0],
    "correlation_mm": [0.5, 1000.0],
    "kernel": "exponential",
    "field_tolerance": 1e-3,
}
BODY: dict[str, Any] = {"params": SMALL, "grid": GRID, "samples": 40, "seed": 5}


async def test_a_tolerant_study_names_tolerance_and_bound_like_the_library(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json=BODY)
        assert r.status_code == 202, r.text
        study = r.json()
        assert study["grid"]["field_tolerance"] == 1e-3
        done = await wait_status(c, study["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        result = (await c.get(f"/v1/studies/{study['id']}/result")).json()
        params = make_params("paper", SMALL)
        coords = ("mu", "sigma_mpa", "patch_mm", "correlation_mm", "kernel", "marginal")
        for point in result["points"]:
            want = run_study(
                params,
                StudyPoint(
                    mu=0.3,
                    sigma_pa=500e6,
                    kernel="exponential",
                    correlation_m=point["correlation_mm"] * 1e-3,
                    n_samples=40,
                    seed=5,
                    field_tolerance=1e-3,
                ),
            ).to_dict()
            assert want["field_tolerance"] == 1e-3 and 0 < want["covariance_error_bound"] <= 1e-3
            assert {k: v for k, v in point.items() if k not in coords} == want
        r = await c.get(f"/v1/studies/{study['id']}/result.csv")
        rows = list(csv.DictReader(io.StringIO(r.text)))
        assert [float(row["field_tolerance"]) for row in rows] == [1e-3, 1e-3]
        bounds = [p["covariance_error_bound"] for p in result["points"]]
        assert [float(row["covariance_error_bound"]) for row in rows] == bounds


async def test_an_exact_study_has_no_tolerance_columns_filled(api: Api) -> None:
    async with api.client() as c:
        body = {**BODY, "grid": {k: v for k, v in GRID.items() if k != "field_tolerance"}, "samples": 8}
        r = await c.post("/v1/studies", json=body)
        assert r.status_code == 202, r.text
        done = await wait_status(c, r.json()["id"], ("succeeded", "failed"))
        assert done["status"] == "succeeded", done
        result = (await c.get(f"/v1/studies/{done['id']}/result")).json()
        assert not any("field_tolerance" in p or "covariance_error_bound" in p for p in result["points"])
        rows = list(csv.DictReader(io.StringIO((await c.get(f"/v1/studies/{done['id']}/result.csv")).text)))
        assert all(row["field_tolerance"] == "" for row in rows)


@pytest.mark.parametrize("value", [-1e-3, 1.0, 1.5, 1e300])
async def test_bad_tolerances_are_422_naming_the_field(api: Api, value: float) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json={**BODY, "grid": {**GRID, "field_tolerance": value}})
        assert r.status_code == 422, r.text
        assert any(d["loc"][:3] == ["body", "grid", "field_tolerance"] for d in r.json()["detail"]), r.text
        field = {"sigma_mpa": 500.0, "kernel": "exponential", "correlation_mm": 1.0, "field_tolerance": value}
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": field})
        assert r.status_code == 422, r.text
        assert any(d["loc"][:3] == ["body", "field", "field_tolerance"] for d in r.json()["detail"]), r.text


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", '"0.1"', "true"])
async def test_non_finite_or_non_number_tolerances_are_422(api: Api, literal: str) -> None:
    body = (
        '{"params": {"nx": 30, "nz": 20}, "samples": 4, "seed": 1, "grid": {"mu": [0.3], "sigma_mpa": [500], '
        '"correlation_mm": [1], "kernel": "exponential", "field_tolerance": ' + literal + "}}"
    )
    async with api.client() as c:
        r = await c.post("/v1/studies", content=body, headers={"content-type": "application/json"})
        assert r.status_code == 422, r.text
        assert "field_tolerance" in r.text


async def test_patch_grids_and_fields_take_no_tolerance(api: Api) -> None:
    async with api.client() as c:
        grid = {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [2.0], "field_tolerance": 1e-3}
        r = await c.post("/v1/studies", json={**BODY, "grid": grid})
        assert r.status_code == 422 and "field_tolerance applies to correlated fields only" in r.text, r.text
        field = {"sigma_mpa": 100.0, "patch_mm": 2.0, "field_tolerance": 1e-3}
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": field})
        assert r.status_code == 422 and "field_tolerance applies to correlated fields only" in r.text, r.text


async def test_tolerant_analysis_and_sweep_name_tolerance_and_bound(api: Api) -> None:
    field = {"sigma_mpa": 500.0, "kernel": "squared-exponential", "correlation_mm": 20.0, "seed": 3}
    params = make_params("paper", SMALL)
    source = CorrelatedField(500e6, "squared-exponential", 20e-3, seed=3, field_tolerance=1e-2)
    modulus, report = source.modulus_and_report(params)
    assert report["field_tolerance"] == 1e-2 and 0 < report["covariance_error_bound"] <= 1e-2
    want = analyse(params, mu=0.3, modulus_pa=modulus).to_dict()
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": {**field, "field_tolerance": 1e-2}})
        assert r.status_code == 200, r.text
        assert r.json() == {**want, **report}
        r = await c.post("/v1/analyses", json={"params": SMALL, "mu": 0.3, "field": field})
        assert r.status_code == 200 and "field_tolerance" not in r.json()
        sweep = {"params": SMALL, "mu_start": 0.2, "mu_stop": 0.3, "mu_step": 0.05}
        r = await c.post("/v1/sweeps", json={**sweep, "field": {**field, "field_tolerance": 1e-2}})
        assert r.status_code == 200, r.text
        assert {k: r.json()[k] for k in report} == report and len(r.json()["points"]) == 3
