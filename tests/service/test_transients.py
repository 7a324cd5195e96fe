"""``POST /v1/transients`` (spec section 15): the core's values, its limits and its errors."""

from __future__ import annotations

import csv
import io
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from service import Settings
from service.jobs import transient_tasks
from service.jobs.specs import TRANSIENT_CELLS_PER_MS
from service.jobs.transient_tasks import decimate
from squeal_model import StudyPoint, make_params, sample_cell_modulus
from squeal_model.montecarlo import run_transient_study
from squeal_model.transient import transient

from .conftest import SMALL, Api, running_api, sqlite_url, wait_status

pytestmark = pytest.mark.service


def _series_of(r: Any, points: int) -> dict[str, Any]:
    keep = decimate(r.q[:, 0], points)
    return {
        "computed_samples": int(r.t_s.size),
        "t_s": r.t_s[keep].tolist(),
        "disc_displacement_m": r.q[keep, 0].tolist(),
        "disc_velocity_m_per_s": r.q_dot[keep, 0].tolist(),
        "pad_displacement_m": r.q[keep, 1].tolist(),
        "pad_tilt_rad": r.q[keep, 2].tolist(),
        "normal_force_n": r.normal_force_n[keep].tolist(),
        "contact_columns": r.contact_columns[keep].tolist(),
        "contact_length_m": r.contact_length_m[keep].tolist(),
    }


async def test_a_transient_is_the_cores(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.3, "duration_ms": 25, "series_points": 500})
    assert r.status_code == 200, r.text
    got = r.json()
    want = transient(make_params("paper"), mu=0.3, duration_s=0.025)
    assert got["summary"] == want.summary()
    assert set(got["summary"]) == set(want.summary())  # the squeal transient --json keys
    assert got["series"] == _series_of(want, 500)
    assert len(got["series"]["t_s"]) <= 500
    # the decimated series keeps the envelope: its largest excursion is the full series'
    y = np.array(got["series"]["disc_displacement_m"])
    assert y.max() == want.q[:, 0].max() and y.min() == want.q[:, 0].min()
    assert got["envelope"]["extrema"] == want.envelope_m.size
    assert max(got["envelope"]["envelope_m"]) == want.envelope_m.max()
    assert got["summary"]["first_peak_disc_displacement_m"] > 1e-8  # mu = 0.3 is unstable: it grew


async def test_a_ramped_transient_on_a_random_field_is_the_cores(api: Api) -> None:
    field = {"sigma_mpa": 300, "patch_mm": 2, "seed": 1}
    body = {
        "mu": 0.25,
        "duration_ms": 10,
        "mu_ramp": [[10, 0.32]],
        "support_displacement_ramp": [[5, 1.1e-3]],
        "params": SMALL,
        "field": field,
        "output_rate_hz": 50_000,
        "perturbation_m": 2e-9,
        "name_branch": False,
    }
    async with api.client() as c:
        r = await c.post("/v1/transients", json=body)
    assert r.status_code == 200, r.text
    params = make_params("paper", SMALL)
    E = sample_cell_modulus(params, 300e6, 2e-3, np.random.default_rng(np.random.SeedSequence(1)))
    want = transient(
        params,
        mu=0.25,
        duration_s=0.01,
        modulus_pa=E,
        mu_ramp=[(0.01, 0.32)],
        support_displacement_ramp=[(0.005, 1.1e-3)],
        output_rate_hz=50_000,
        perturbation_m=2e-9,
        name_branch=False,
    )
    got = r.json()
    assert got["summary"] == want.summary()
    assert got["series"] == _series_of(want, 2000)  # 501 samples: all of them
    assert got["series"]["computed_samples"] == 501 == len(got["series"]["t_s"])


def test_decimation_keeps_each_blocks_extremes_in_time_order() -> None:
    rng = np.random.default_rng(3)
    y = rng.standard_normal(10_001)
    keep = decimate(y, 100)
    assert keep.size <= 100 and np.all(np.diff(keep) > 0)
    edges = np.linspace(0, y.size, 51).round().astype(int)
    for a, b in itertools.pairwise(edges):
        inside = keep[(keep >= a) & (keep < b)]
        assert y[a:b].max() in y[inside] and y[a:b].min() in y[inside]
    assert np.array_equal(decimate(y[:50], 100), np.arange(50))


@pytest.fixture
def no_work(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    calls: list[Any] = []

    def spy(*args: Any, **kwargs: Any) -> Any:
        calls.append(args)
        raise AssertionError("the transient ran")

    monkeypatch.setattr(transient_tasks, "transient", spy)
    return calls


@pytest.mark.parametrize(
    ("body", "loc", "words"),
    [
        ({"mu": 0.3, "duration_ms": 10_000, "output_rate_hz": 1e6}, ["output_rate_hz"], "SQUEAL_MAX_TRANSIENT_SAMPLES"),
        ({"mu": 0.3, "duration_ms": 10, "mu_ramp": [[5, 0.3], [4, 0.31]]}, ["mu_ramp"], "point 1 at 4 ms follows 5 ms"),
        ({"mu": 0.3, "duration_ms": 10, "mu_ramp": [[5, 3.0]]}, ["mu_ramp", 0, 1], "<= 2, got 3"),
        ({"mu": 0.3, "duration_ms": 10, "mu_ramp": [[5, 0.3, 1]]}, ["mu_ramp", 0], "at most 2 items"),
        ({"mu": 0.3, "duration_ms": 10, "mu_ramp": [[-1, 0.3]]}, ["mu_ramp"], "-1 ms is negative"),
        ({"mu": 0.3, "duration_ms": 10, "mu_ramp": [[0, 0.31]]}, ["mu_ramp"], "value at t = 0 is 0.3"),
        ({"mu": 0.3, "duration_ms": 0}, ["duration_ms"], "greater than 0"),
        ({"mu": 0.3, "duration_ms": 20_000}, ["duration_ms"], "less than or equal to 10000"),
        ({"mu": 2.5, "duration_ms": 10}, ["mu"], "less than or equal to 2"),
        ({"mu": 0.3, "duration_ms": 10, "series_points": 10}, ["series_points"], "greater than or equal to 16"),
        ({"mu": 0.3}, ["duration_ms"], "Field required"),
    ],
)
async def test_bad_input_is_422_before_any_work(
    api: Api, no_work: list[Any], body: dict[str, Any], loc: list[Any], words: str
) -> None:
    async with api.client() as c:
        r = await c.post("/v1/transients", json=body)
    assert r.status_code == 422, r.text
    errors = r.json()["detail"]
    assert any(e["loc"][1 : 1 + len(loc)] == loc and words in e["msg"] for e in errors), errors
    assert no_work == []


async def test_the_branch_sweep_counts_against_the_sweep_cost(tmp_path: Path, no_work: list[Any]) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_sweep_cost=30_000)
    async with running_api(settings) as a, a.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.3, "duration_ms": 1, "params": SMALL})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "name_branch"], error
    assert "600 cells = 36600" in error["msg"] and "SQUEAL_MAX_SWEEP_COST" in error["msg"], error  # 61 friction values
    assert no_work == []


async def test_a_perturbation_that_opens_every_column_is_422_naming_it(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.3, "duration_ms": 1, "perturbation_m": -1e-4})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "perturbation_m"], error


async def test_the_output_limit_is_configurable(tmp_path: Path, no_work: list[Any]) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_transient_samples=1000)
    async with running_api(settings) as a, a.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.3, "duration_ms": 10, "output_rate_hz": 100_000})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert "1001 output samples" in error["msg"] and "the limit is 1000" in error["msg"], error


# -- transient Monte-Carlo studies ----------------------------------------------------------------
TRANSIENT_STUDY = {
    "params": SMALL,
    "grid": {"mu": [0.25, 0.3], "sigma_mpa": [300], "patch_mm": [2]},
    "samples": 12,
    "seed": 5,
    "transient_max_ms": 20,
    "audible_velocity_m_per_s": 5e-4,
}


async def test_a_transient_studys_rows_are_the_cores(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/studies", json=TRANSIENT_STUDY)
        assert r.status_code == 202, r.text
        study = r.json()
        assert (study["transient_max_ms"], study["audible_velocity_m_per_s"]) == (20, 5e-4)
        await wait_status(c, study["id"], ("succeeded",))
        result = (await c.get(f"/v1/studies/{study['id']}/result")).json()
        text = (await c.get(f"/v1/studies/{study['id']}/result.csv")).text
    params = make_params("paper", SMALL)
    rows = list(csv.DictReader(io.StringIO(text)))
    assert len(result["points"]) == len(rows) == 2
    for point, row in zip(result["points"], rows, strict=True):
        core = StudyPoint(mu=point["mu"], sigma_pa=300e6, patch_m=2e-3, n_samples=12, seed=5)
        want = run_transient_study(params, core, max_duration_s=0.02, audible_velocity_m_per_s=5e-4).to_dict()
        got = {
            k: v
            for k, v in point.items()
            if k not in ("mu", "sigma_mpa", "patch_mm", "correlation_mm", "kernel", "marginal")
        }
        assert got == want
        t = want["transient"]
        assert float(row["audible_fraction"]) == t["audible_fraction"]
        assert [float(row["audible_ci95_low"]), float(row["audible_ci95_high"])] == t["audible_ci95"]
        assert int(row["unstable_unsaturated"]) == t["unstable_unsaturated"]
        assert int(row["unstable_quiet"]) == t["unstable_quiet"] and int(row["audible"]) == t["audible"]
    # the grid's stable and unstable points differ: the transient ran (an unstable sample is audible or counted)
    assert result["points"][1]["unstable"] > 0


async def test_a_modal_studys_csv_and_result_have_no_transient_columns(api: Api) -> None:
    body = {k: v for k, v in TRANSIENT_STUDY.items() if k not in ("transient_max_ms", "audible_velocity_m_per_s")}
    async with api.client() as c:
        study = (await c.post("/v1/studies", json={**body, "samples": 2})).json()
        assert study["transient_max_ms"] is None
        await wait_status(c, study["id"], ("succeeded",))
        result = (await c.get(f"/v1/studies/{study['id']}/result")).json()
        header = (await c.get(f"/v1/studies/{study['id']}/result.csv")).text.splitlines()[0]
    assert "transient" not in result["points"][0] and "audible" not in header


async def test_an_audible_threshold_needs_a_transient(api: Api) -> None:
    body = {k: v for k, v in TRANSIENT_STUDY.items() if k != "transient_max_ms"}
    async with api.client() as c:
        r = await c.post("/v1/studies", json=body)
    assert r.status_code == 422 and "needs transient_max_ms" in r.text, r.text


async def test_a_transient_study_counts_its_transients_cost(tmp_path: Path) -> None:
    # 2 points x 12 samples x 600 cells = 14 400 for the modes; 20 ms of transient add 4.8e6 cells a sample
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_study_cost=1_000_000)
    modal = {k: v for k, v in TRANSIENT_STUDY.items() if k not in ("transient_max_ms", "audible_velocity_m_per_s")}
    async with running_api(settings) as a, a.client() as c:
        r = await c.post("/v1/studies", json=TRANSIENT_STUDY)
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "samples"] and "SQUEAL_MAX_STUDY_COST" in error["msg"], error
        assert f"20 ms of transient x {TRANSIENT_CELLS_PER_MS} cells per ms" in error["msg"], error
        assert (await c.post("/v1/studies", json=modal)).status_code == 202


def test_the_ramp_holds_are_counted_as_the_core_makes_them() -> None:
    from service.api.transients import ramp_holds
    from squeal_model.transient import PiecewiseLinear, _holds

    mu = PiecewiseLinear.make("mu", 0.25, [(0.005, 0.3), (0.009, 0.3), (0.0123, 0.31)])
    u = PiecewiseLinear.make("u", 1e-3, [(0.002, 1.1e-3)])
    for duration in (0.001, 0.005, 0.0101, 0.02):
        assert ramp_holds(duration, [mu, u]) == len(_holds([mu, u], duration, 2e-6))


async def test_long_ramps_and_long_runs_are_422_before_any_work(tmp_path: Path, no_work: list[Any]) -> None:
    settings = Settings(
        database_url=sqlite_url(tmp_path), runner="inline", max_transient_ramp_holds=2500, max_transient_duration_ms=50
    )
    async with running_api(settings) as a, a.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.25, "duration_ms": 20, "mu_ramp": [[6, 0.3]]})
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "mu_ramp"] and "over 3001 intervals" in error["msg"], error
        assert "SQUEAL_MAX_TRANSIENT_RAMP_HOLDS" in error["msg"]
        # stopping at the first peak solves every hold's equilibrium too: twice the cost
        ramp = {"mu": 0.25, "duration_ms": 3, "mu_ramp": [[3, 0.3]]}
        r = await c.post("/v1/transients", json={**ramp, "stop_at_first_peak": True})
        assert r.status_code == 422, r.text
        assert "1500 intervals" in r.text and "x 2 (stop_at_first_peak" in r.text and "= 3000" in r.text, r.text
        r = await c.post("/v1/transients", json={"mu": 0.25, "duration_ms": 60})
        assert r.status_code == 422, r.text
        (error,) = r.json()["detail"]
        assert error["loc"] == ["body", "duration_ms"] and "SQUEAL_MAX_TRANSIENT_DURATION_MS" in error["msg"], error
    assert no_work == []


async def test_the_branch_sweep_counts_against_the_sweep_points(tmp_path: Path, no_work: list[Any]) -> None:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_sweep_points=101)
    async with running_api(settings) as a, a.client() as c:
        r = await c.post("/v1/transients", json={"mu": 0.6, "duration_ms": 1, "params": SMALL})
    assert r.status_code == 422, r.text
    (error,) = r.json()["detail"]
    assert error["loc"] == ["body", "name_branch"] and "121 friction coefficients" in error["msg"], error
    assert no_work == []


def test_a_transient_points_chunks_compose_to_the_cores_study() -> None:
    # the service's chunks at multiples of the batch, encoded and summarised as the workers do
    from service.jobs.transient_tasks import encode_transient_batch, summarise_transient_chunks
    from squeal_model.montecarlo import transient_sample_range

    params = make_params("paper", SMALL)
    point = StudyPoint(mu=0.3, sigma_pa=300e6, patch_m=2e-3, n_samples=10, seed=8)
    options = {"max_duration_s": 0.02, "perturbation_m": 1e-9}
    chunks = [
        (a, b, encode_transient_batch(transient_sample_range(params, point, a, b, batch_size=4, **options)))
        for a, b in ((4, 8), (0, 4), (8, 10))
    ]
    got = summarise_transient_chunks(chunks, audible_velocity_m_per_s=1e-3, **options)
    want = run_transient_study(params, point, max_duration_s=0.02, batch_size=4).to_dict()
    assert got == want
