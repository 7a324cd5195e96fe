"""The web page's routes on the ASGI transport: the page, its assets and ``POST /ui/api/analysis``."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import get_args

import pytest

from service.schemas import Kernel, Marginal
from squeal_model import preset_names

from .conftest import SMALL, Api

pytestmark = pytest.mark.service

PLOTLY = Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))


async def test_the_page_its_assets_and_no_other_origin(api: Api) -> None:
    async with api.client(auth=False) as c:
        page = await c.get("/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        csp = page.headers["content-security-policy"]
        assert "default-src 'self'" in csp and "connect-src 'self'" in csp and "script-src 'self'" in csp
        for name in (*preset_names(), *get_args(Kernel), *get_args(Marginal)):
            assert f"<option>{name}</option>" in page.text
        assert (await c.get("/ui", follow_redirects=True)).text == page.text
        for name, media_type in (("app.js", "text/javascript"), ("style.css", "text/css")):
            r = await c.get(f"/ui/static/{name}")
            assert r.status_code == 200 and r.headers["content-type"].startswith(media_type)
            assert f"/ui/static/{name}" in page.text
        plotly = await c.get("/ui/static/plotly.min.js")  # httpx asks for gzip and decodes it
        assert plotly.status_code == 200 and plotly.headers["content-encoding"] == "gzip"
        assert plotly.content == PLOTLY.read_bytes()
        assert int(plotly.headers["content-length"]) < len(plotly.content) / 2
        plain = await c.get("/ui/static/plotly.min.js", headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in plain.headers and plain.content == plotly.content
        assert plain.headers["etag"] != plotly.headers["etag"]
        again = await c.get("/ui/static/plotly.min.js", headers={"If-None-Match": plotly.headers["etag"]})
        assert again.status_code == 304 and again.content == b""
        missing = await c.get("/ui/static/../app.py")
        assert missing.status_code == 404
        assert (await c.get("/ui/static/index.html")).status_code == 404
        schema = (await c.get("/openapi.json")).json()
        assert not [p for p in schema["paths"] if p == "/" or p.startswith("/ui")]


async def test_analysis_with_its_pressure_map(api: Api) -> None:
    body = {"mu": 0.3, "params": SMALL, "field": {"sigma_mpa": 500, "patch_mm": 2, "seed": 3}}
    async with api.client(auth=False) as c:
        r = await c.post("/ui/api/analysis", json=body)
        assert r.status_code == 401
    async with api.client() as c:
        r = await c.post("/ui/api/analysis", json=body)
        assert r.status_code == 200, r.text
        got = r.json()
        assert got["analysis"] == (await c.post("/v1/analyses", json=body)).json()
        p = got["pressure"]
        assert len(p["x_mm"]) == SMALL["nx"] and len(p["z_mm"]) == SMALL["nz"]
        assert [len(row) for row in p["pressure_mpa"]] == [SMALL["nx"]] * SMALL["nz"]
        peak = max(max(row) for row in p["pressure_mpa"])
        assert peak == pytest.approx(got["analysis"]["max_pressure_pa"] / 1e6, rel=1e-6)
        assert min(min(row) for row in p["pressure_mpa"]) == 0.0  # the open part of the pad
        assert p["x_mm"] == sorted(p["x_mm"]) and p["z_mm"][0] > 0

        bad = await c.post("/ui/api/analysis", json={**body, "field": {"sigma_mpa": 500, "patch_mm": -1}})
        assert bad.status_code == 422
        assert bad.json()["detail"][0]["loc"] == ["body", "field", "patch_mm"]
        unknown = await c.post("/ui/api/analysis", json={"mu": 0.3, "params": {"no_such": 1}})
        assert unknown.status_code == 422
        assert unknown.json()["detail"][0]["loc"] == ["body", "params", "no_such"]
