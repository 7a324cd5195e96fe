"""Issue 23: every request's work is bounded in time and memory before it starts, and checked against
the key's quota and the limits first; heavy work runs in the workers, never in the API process."""

from __future__ import annotations

import tracemalloc
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest

from service import Settings
from service.jobs import specs, store
from squeal_model import make_params

from .conftest import SMALL, Api, running_api, sqlite_url

pytestmark = pytest.mark.service

WORST_STUDY: dict[str, Any] = {
    "params": {"nx": 1000, "nz": 1000},
    "grid": {"mu": [round(i * 0.001, 3) for i in range(1000)], "sigma_mpa": [0], "patch_mm": [1]},
    "samples": 1,
    "seed": 1,
}


@pytest.fixture
async def one_study(tmp_path: Path) -> AsyncIterator[Api]:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_running_per_key=1, retry_after_s=3)
    async with running_api(settings) as a:
        yield a


def _queue_study_behind_the_manager(api: Api, max_active: int = 1) -> str:
    """A queued study of the first key that the manager does not run (stored after its start)."""
    sessions = api.app.state.sessions
    key = store.find_key(sessions, api.key)
    assert key is not None
    spec = store.StudySpec(
        preset="paper",
        params=dict(SMALL),
        grid={"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]},
        samples=1,
        seed=0,
        tolerance=1e-6,
        chunk_samples=1024,
    )
    study, created = store.create_study(
        sessions, key.id, spec, request_hash="x", idempotency_key=None, max_active=max_active
    )
    assert created
    return study.id


async def test_a_key_at_its_limit_gets_429_before_any_validation_work(
    one_study: Api, monkeypatch: pytest.MonkeyPatch
) -> None:
    _queue_study_behind_the_manager(one_study)
    validated: list[Any] = []
    real_spec = specs.study_spec

    def spy(body: Any, settings: Settings) -> Any:
        validated.append(body)
        return real_spec(body, settings)

    monkeypatch.setattr(specs, "study_spec", spy)
    async with one_study.client() as c:
        r = await c.post("/v1/studies", json=WORST_STUDY)
        assert r.status_code == 429, r.text
        assert r.headers["retry-after"] == "3"
        assert r.json()["detail"].startswith("this key already has 1 unfinished studies (limit 1")
        assert validated == []  # neither the limits nor the numerics probe ran for it
        # another key is not at its limit: its request is validated as before
        async with one_study.client(one_study.other_key) as other:
            r = await other.post("/v1/studies", json={**WORST_STUDY, "samples": 0})
            assert r.status_code == 422, r.text
        assert len(validated) == 0  # a schema error stops before study_spec too


async def test_an_idempotent_retry_at_the_limit_returns_its_study(one_study: Api) -> None:
    body = {"params": SMALL, "grid": {"mu": [0.3], "sigma_mpa": [100.0], "patch_mm": [3.0]}, "samples": 1, "seed": 0}
    async with one_study.client() as c:
        first = await c.post("/v1/studies", json=body, headers={"Idempotency-Key": "k1"})
        assert first.status_code == 202, first.text
        _queue_study_behind_the_manager(one_study, max_active=2)  # the key is at its limit now
        again = await c.post("/v1/studies", json=body, headers={"Idempotency-Key": "k1"})
        assert again.status_code == 202, again.text
        assert again.json()["id"] == first.json()["id"]
        r = await c.post("/v1/studies", json=body, headers={"Idempotency-Key": "k2"})
        assert r.status_code == 429, r.text


def _peak_bytes(fn: Any) -> int:
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_the_submit_probe_builds_no_pressure_maps_and_is_bounded() -> None:
    # 300 friction coefficients at the paper's 300 x 200 cells: the probe once built a pressure
    # map per coefficient (300 x 60 000 numbers, 144 MB) in the API process.
    params = make_params("paper", {})
    mus = [round(0.001 * i, 3) for i in range(300)]
    peak = _peak_bytes(lambda: specs.probe_numerics(params, mus, 1e-6))
    assert peak < 32 << 20, peak


def test_the_probe_solves_a_bounded_number_of_columns() -> None:
    mus = [i * 1e-3 for i in range(1000)]
    assert specs.probe_mus(mus, 300) == sorted(mus)
    few = specs.probe_mus(mus, 100_000)
    assert len(few) * 100_000 <= specs.PROBE_MAX_COLUMNS
    assert few[0] == 0.0 and few[-1] == mus[-1] and few == sorted(set(few))
    params = make_params("paper", {"nx": 100_000, "nz": 10})
    peak = _peak_bytes(lambda: specs.probe_numerics(params, mus, 1e-6))
    assert peak < 32 << 20, peak


# -- item 3: fields are generated in the workers, after the synchronous requests' cap --------------

CORRELATED = {"sigma_mpa": 300, "kernel": "exponential", "correlation_mm": 10, "seed": 1}
PATCHES = {"sigma_mpa": 300, "patch_mm": 2, "seed": 1}


def _spy_fields(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """Record the thread of every field generation (random fields and uploaded files)."""
    import threading

    from service.api import analyses
    from squeal_model.field_source import CorrelatedField, PatchField

    where: list[str] = []
    for cls in (PatchField, CorrelatedField):
        real = cls.modulus

        def spy(self: Any, params: Any, _real: Any = real) -> Any:
            where.append(threading.current_thread().name)
            return _real(self, params)

        monkeypatch.setattr(cls, "modulus", spy)
    real_parse = analyses.parse_field

    def parse_spy(*args: Any, **kwargs: Any) -> Any:
        where.append(threading.current_thread().name)
        return real_parse(*args, **kwargs)

    monkeypatch.setattr(analyses, "parse_field", parse_spy)
    return where


@pytest.mark.parametrize("field", [CORRELATED, PATCHES])
async def test_a_field_is_not_generated_before_the_synchronous_cap(
    api: Api, monkeypatch: pytest.MonkeyPatch, field: dict[str, Any]
) -> None:
    where = _spy_fields(monkeypatch)
    work = api.app.state.manager.sync
    work.running = work.limit  # every synchronous slot is taken
    try:
        async with api.client() as c:
            for path, body in [
                ("/v1/analyses", {"mu": 0.3, "params": {"nx": 1000, "nz": 1000}, "field": field}),
                ("/v1/sweeps", {"mu_start": 0.1, "mu_stop": 0.2, "mu_step": 0.1, "params": SMALL, "field": field}),
                ("/v1/sensitivity", {"mu": 0.3, "pair": ["pad_translation", "pad_tilt"], "field": field}),
                ("/ui/api/analysis", {"mu": 0.3, "params": SMALL, "field": field}),
            ]:
                r = await c.post(path, json=body)
                assert r.status_code == 429, (path, r.text)
    finally:
        work.running = 0
    assert where == []


async def test_fields_are_generated_by_the_worker(api: Api, monkeypatch: pytest.MonkeyPatch) -> None:
    import io

    import numpy as np

    where = _spy_fields(monkeypatch)
    params = make_params("paper", SMALL)
    buf = io.BytesIO()
    np.save(buf, np.full((params.nz, params.nx), params.young_modulus_pa))
    async with api.client() as c:
        for field in (CORRELATED, PATCHES):
            r = await c.post("/v1/analyses", json={"mu": 0.3, "params": SMALL, "field": field})
            assert r.status_code == 200, r.text
        r = await c.post(
            "/v1/analyses/upload",
            data={"request": '{"mu": 0.3, "params": {"nx": 30, "nz": 20}}'},
            files={"field": ("f.npy", buf.getvalue(), "application/octet-stream")},
        )
        assert r.status_code == 200, r.text
        # a bad field is still a 422 naming it, found by the worker
        r = await c.post(
            "/v1/analyses/upload",
            data={"request": '{"mu": 0.3, "params": {"nx": 30, "nz": 20}}'},
            files={"field": ("f.csv", b"1,2\n3,4\n", "text/csv")},
        )
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "field"]
    assert len(where) == 4 and all(name.startswith("squeal-inline") for name in where), where


async def test_a_field_that_cannot_be_drawn_is_422_before_any_work(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"mu": 0.3, "params": SMALL, "field": {"sigma_mpa": 2000, "patch_mm": 2}})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "field", "sigma_mpa"]
        r = await c.post(
            "/v1/analyses", json={"mu": 0.3, "params": SMALL, "field": {"sigma_mpa": 100, "patch_mm": 1e-6}}
        )
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "field", "patch_mm"]


# -- items 4 and 14: bodies are bounded before validation; media types and duplicate keys ----------


async def test_a_body_of_many_unknown_keys_is_rejected_early_with_a_short_answer(api: Api) -> None:
    keys = ",".join(f'"k{i}": 0' for i in range(500_000))
    content = f'{{"mu": 0.3, {keys}}}'.encode()
    assert len(content) > 5_000_000
    async with api.client() as c:
        r = await c.post("/v1/analyses", content=content, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text[:500]
    assert len(r.content) < 2000, len(r.content)
    assert "at most" in r.json()["detail"][0]["msg"]


async def test_long_lists_are_rejected_before_they_are_validated(api: Api) -> None:
    content = (
        '{"grid": {"mu": [' + ",".join(["0.1"] * 2_000_000) + '], "sigma_mpa": [1], "patch_mm": [1]}, '
        '"samples": 1, "seed": 0}'
    ).encode()
    async with api.client() as c:
        r = await c.post("/v1/studies", content=content, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text[:500]
    assert r.json()["detail"][0]["msg"].startswith("the body has about 2000")


async def test_at_most_20_errors_are_listed(api: Api) -> None:
    unknown = {f"k{i}": 0 for i in range(200)}
    async with api.client() as c:
        r = await c.post("/v1/analyses", json={"mu": 0.3, **unknown})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert len(detail) <= 20, len(detail)
    assert detail[-1]["msg"].startswith("and ") and detail[-1]["msg"].endswith(" more errors")


async def test_deep_nesting_is_422(api: Api) -> None:
    async with api.client() as c:
        for depth in (40, 100_000):
            content = b'{"mu": 0.3, "params": ' + b"[" * depth + b"]" * depth + b"}"
            r = await c.post("/v1/analyses", content=content, headers={"Content-Type": "application/json"})
            assert r.status_code == 422, (depth, r.text[:300])
            assert "nests deeper" in r.json()["detail"][0]["msg"]


@pytest.mark.parametrize(
    ("path", "body"),
    [
        ("/v1/analyses", '{"mu": 0.3, "mu": 0.5}'),
        ("/v1/sweeps", '{"mu_start": 0.1, "mu_stop": 0.3, "mu_step": 0.1, "params": {"nx": 30, "nx": 40}}'),
        (
            "/v1/studies",
            '{"grid": {"mu": [0.3], "sigma_mpa": [1], "patch_mm": [1]}, "samples": 1, "seed": 0, "seed": 1}',
        ),
        ("/v1/sensitivity", '{"mu": 0.3, "mu": 0.2}'),
    ],
)
async def test_duplicate_keys_are_422(api: Api, path: str, body: str) -> None:
    async with api.client() as c:
        r = await c.post(path, content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert "appears twice" in r.json()["detail"][0]["msg"], r.text


async def test_duplicate_keys_in_an_upload_request_are_422(api: Api) -> None:
    async with api.client() as c:
        r = await c.post(
            "/v1/analyses/upload",
            data={"request": '{"mu": 0.3, "mu": 0.4}'},
            files={"field": ("f.csv", b"1,2\n3,4\n", "text/csv")},
        )
    assert r.status_code == 422, r.text
    assert "appears twice" in r.json()["detail"][0]["msg"], r.text


@pytest.mark.parametrize("content_type", ["text/plain", "application/x-www-form-urlencoded", "multipart/form-data"])
async def test_json_sent_as_another_media_type_is_415(api: Api, content_type: str) -> None:
    async with api.client() as c:
        for path in ("/v1/analyses", "/v1/studies", "/v1/sweeps", "/v1/sensitivity"):
            r = await c.post(path, content=b'{"mu": 0.3}', headers={"Content-Type": content_type})
            assert r.status_code == 415, (path, r.status_code, r.text)
            assert "must be JSON" in r.json()["detail"]


async def test_json_sent_to_the_upload_is_415(api: Api) -> None:
    async with api.client() as c:
        r = await c.post("/v1/analyses/upload", json={"request": '{"mu": 0.3}'})
    assert r.status_code == 415, r.text
    assert "must be a form" in r.json()["detail"]


# -- item 8: integers beyond the floats -------------------------------------------------------------

HUGE = "1" + "0" * 400


@pytest.mark.parametrize(
    ("path", "content"),
    [
        ("/v1/analyses", f'{{"mu": 0.3, "params": {{"disc_mass_kg": {HUGE}}}}}'),
        ("/v1/sweeps", f'{{"mu_start": 0.1, "mu_stop": 0.2, "mu_step": 0.1, "params": {{"disc_mass_kg": {HUGE}}}}}'),
        ("/v1/sensitivity", f'{{"mu": 0.3, "params": {{"disc_mass_kg": {HUGE}}}}}'),
        (
            "/v1/studies",
            f'{{"grid": {{"mu": [0.3], "sigma_mpa": [1], "patch_mm": [1]}}, "samples": 1, "seed": 0, '
            f'"params": {{"disc_mass_kg": {HUGE}}}}}',
        ),
        ("/ui/api/analysis", f'{{"mu": 0.3, "params": {{"disc_mass_kg": {HUGE}}}}}'),
    ],
)
async def test_a_401_digit_integer_parameter_is_422(api: Api, path: str, content: str) -> None:
    async with api.client() as c:
        r = await c.post(path, content=content, headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text[:300]
    assert r.json()["detail"][0]["loc"][:3] == ["body", "params", "disc_mass_kg"], r.text[:300]


async def test_a_401_digit_integer_parameter_of_an_upload_is_422(api: Api) -> None:
    async with api.client() as c:
        r = await c.post(
            "/v1/analyses/upload",
            data={"request": f'{{"mu": 0.3, "params": {{"disc_mass_kg": {HUGE}}}}}'},
            files={"field": ("f.csv", b"1,2\n3,4\n", "text/csv")},
        )
    assert r.status_code == 422, r.text[:300]
    assert r.json()["detail"][0]["loc"][:4] == ["body", "request", "params", "disc_mass_kg"], r.text[:300]


@pytest.mark.parametrize("value", [10**400, -(10**400)], ids=["positive", "negative"])
def test_the_library_rejects_integers_beyond_the_floats(value: int) -> None:
    from squeal_model import InvalidParameterError

    with pytest.raises(InvalidParameterError, match="disc_mass_kg: must be finite and positive, got an integer beyond"):
        make_params("paper", {"disc_mass_kg": value})


# -- item 9: the metrics' labels are bounded ---------------------------------------------------------


async def test_made_up_methods_and_paths_share_one_label_value(api: Api) -> None:
    import re

    async with api.client() as c:
        for i in range(60):
            await c.request(f"X{i}FOO", "/v1/studies")
            await c.request(f"Y{i}", f"/made/up/{i}")
            await c.get(f"/nothing-here-{i}")
        text = (await c.get("/metrics")).text
    lines = [ln for ln in text.splitlines() if ln.startswith("squeal_http_request_duration_seconds_count")]
    methods = {m for ln in lines for m in re.findall(r'method="([^"]*)"', ln)}
    routes = {m for ln in lines for m in re.findall(r'route="([^"]*)"', ln)}
    assert methods <= {"GET", "POST", "other"}, methods
    assert not any("made" in r or "nothing" in r for r in routes), routes
    assert len(lines) < 20, lines


# -- item 11: physically meaningless parameters ------------------------------------------------------

MEANINGLESS = [
    ("pad_inertia_kg_m2", 1e-300),
    ("pad_mass_kg", 1e308),
    ("disc_mass_kg", 1e308),
    ("disc_mass_kg", 1e-300),
    ("young_modulus_pa", 1e-200),
    ("support_stiffness_1_n_per_m", 1e300),
]


@pytest.mark.parametrize(("name", "value"), MEANINGLESS)
async def test_physically_meaningless_parameters_are_422(api: Api, name: str, value: float) -> None:
    params = {**SMALL, name: value}
    async with api.client() as c:
        for path, body in [
            ("/v1/analyses", {"mu": 0.3, "params": params}),
            ("/v1/sweeps", {"mu_start": 0.1, "mu_stop": 0.3, "mu_step": 0.1, "params": params}),
            (
                "/v1/studies",
                {"params": params, "grid": {"mu": [0.3], "sigma_mpa": [0], "patch_mm": [1]}, "samples": 1, "seed": 0},
            ),
        ]:
            r = await c.post(path, json=body)
            assert r.status_code == 422, (path, r.text)
            error = r.json()["detail"][0]
            assert error["loc"] == ["body", "params", name], (path, error)
            assert "times the scale" in error["msg"], error


@pytest.mark.parametrize(("name", "value"), MEANINGLESS)
def test_the_library_rejects_values_far_from_the_rigs_scale(name: str, value: float) -> None:
    from squeal_model import InvalidParameterError
    from squeal_model.params import MAX_SCALE_RATIO, SCALE

    with pytest.raises(InvalidParameterError, match=f"^{name}: .* times the scale"):
        make_params("paper", {name: value})
    # the bounds themselves are accepted, either preset
    for preset in ("paper", "paper-as-printed"):
        make_params(preset, {name: SCALE[name] * MAX_SCALE_RATIO * 0.999})
        make_params(preset, {name: SCALE[name] / MAX_SCALE_RATIO * 1.001})


def test_zero_stays_a_valid_support_stiffness_arm_and_displacement() -> None:
    make_params("paper", {"support_stiffness_1_n_per_m": 0.0, "friction_arm_m": 0.0})
    make_params("paper", {"support_displacement_m": -1e-3})


# -- item 7: figures are bounded, rendered by a worker, once per study -------------------------------


def _points(sigmas: list[float], patches: list[float]) -> list[dict[str, Any]]:
    return [
        {
            "mu": 0.3,
            "sigma_mpa": s,
            "patch_mm": p,
            "correlation_mm": None,
            "kernel": None,
            "marginal": "truncnormal",
            "unstable_fraction": 0.1,
            "ci95": [0.05, 0.15],
        }
        for s in sigmas
        for p in patches
    ]


def test_a_figure_draws_a_bounded_number_of_curves(monkeypatch: pytest.MonkeyPatch) -> None:
    from service.figures import MAX_LINES, render_figure
    from squeal_model.paper import figures as paper_figures

    curves: list[str] = []
    real = paper_figures.fraction_axes

    def count(*args: Any, **kwargs: Any) -> None:
        curves.append(kwargs["label"])
        real(*args, **kwargs)

    monkeypatch.setattr(paper_figures, "fraction_axes", count)
    png = render_figure("unstable-vs-patch", _points([float(s) for s in range(1, 101)], [1.0]))
    assert png.startswith(b"\x89PNG")
    assert len(curves) == MAX_LINES, curves
    assert curves[0] == "1" and curves[-1] == "100"  # the smallest and the largest are kept


def test_patch_ticks_are_plain_numbers(monkeypatch: pytest.MonkeyPatch) -> None:
    from matplotlib.figure import Figure

    from service.figures import render_figure

    labels: list[str] = []
    real = Figure.savefig

    def capture(self: Figure, *args: Any, **kwargs: Any) -> Any:
        out = real(self, *args, **kwargs)
        for ax in self.axes:
            labels.extend(t.get_text() for t in ax.get_xticklabels(minor=False) + ax.get_xticklabels(minor=True))
        return out

    monkeypatch.setattr(Figure, "savefig", capture)
    render_figure("unstable-vs-patch", _points([100.0, 300.0], [1.0, 2.0]))
    shown = {t for t in labels if t}
    assert {"1", "2"} <= shown, shown
    assert not any("10^" in t or "times" in t for t in shown), shown


async def test_a_figure_is_rendered_once_by_a_worker(api: Api, monkeypatch: pytest.MonkeyPatch) -> None:
    import asyncio
    import threading

    from service.api import studies as studies_api

    from .conftest import wait_status

    renders: list[str] = []
    real = studies_api.render_figure

    def spy(*args: Any) -> bytes:
        renders.append(threading.current_thread().name)
        return real(*args)

    monkeypatch.setattr(studies_api, "render_figure", spy)
    body = {
        "params": SMALL,
        "grid": {"mu": [0.3], "sigma_mpa": [50.0, 100.0], "patch_mm": [2.0]},
        "samples": 2,
        "seed": 3,
    }
    async with api.client() as c:
        sid = (await c.post("/v1/studies", json=body)).json()["id"]
        await wait_status(c, sid, ("succeeded",))
        rs = await asyncio.gather(*(c.get(f"/v1/studies/{sid}/figures/unstable-vs-patch.png") for _ in range(4)))
        rs.append(await c.get(f"/v1/studies/{sid}/figures/unstable-vs-patch.png"))
        assert all(r.status_code == 200 for r in rs), [r.text[:200] for r in rs]
        assert len({r.content for r in rs}) == 1
        # another key sees no figure of this study
        async with api.client(api.other_key) as other:
            assert (await other.get(f"/v1/studies/{sid}/figures/unstable-vs-patch.png")).status_code == 404
    assert len(renders) == 1, renders
    assert renders[0].startswith("squeal-inline"), renders


# -- item 2: the cost model counts cells and series lengths ------------------------------------------


@pytest.fixture
async def small_costs(tmp_path: Path) -> AsyncIterator[Api]:
    settings = Settings(database_url=sqlite_url(tmp_path), runner="inline", max_sweep_cost=50_000)
    async with running_api(settings) as a:
        yield a


async def test_the_default_pair_sweep_counts_against_the_sweep_cost(small_costs: Api) -> None:
    async with small_costs.client() as c:
        # 101 friction coefficients x 600 cells = 60 600 > 50 000
        r = await c.post("/v1/sensitivity", json={"mu": 0.3, "params": SMALL})
        assert r.status_code == 422, r.text
        error = r.json()["detail"][0]
        assert error["loc"] == ["body", "pair"]
        assert (
            "101 friction coefficients x 600 cells = 60600" in error["msg"] and "SQUEAL_MAX_SWEEP_COST" in error["msg"]
        )
        # with the pair given there is no sweep
        r = await c.post("/v1/sensitivity", json={"mu": 0.3, "params": SMALL, "pair": ["pad_translation", "pad_tilt"]})
        assert r.status_code == 200, r.text
