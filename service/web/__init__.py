"""The browser page of the service: ``GET /`` serves a single-page app that talks to ``/v1``.

Every asset comes from this package or from a pinned package installed with the service
(``plotly`` ships ``plotly.min.js``); the page loads nothing from elsewhere (its
Content-Security-Policy allows only the service's own origin). The page keeps the API key in
the tab's ``sessionStorage`` and sends it as ``Authorization: Bearer`` on every API call.

One route is the page's own: ``POST /ui/api/analysis`` is ``POST /v1/analyses`` plus the contact
pressure map of the equilibrium, which the public analysis object does not carry.
"""

from __future__ import annotations

import functools
import gzip
import hashlib
import html
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any, get_args

import numpy as np
from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from starlette.concurrency import run_in_threadpool

from squeal_model import ModelParams, analyse, preset_names

from ..api import analyses
from ..api.deps import CurrentKey, ManagerDep, SettingsDep
from ..errors import ApiError
from ..jobs.tasks import check_stop_token
from ..schemas import AnalysisCreate, Kernel, Marginal

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

_STATIC = Path(__file__).parent / "static"
_PLOTLY = Path(str(resources.files("plotly") / "package_data" / "plotly.min.js"))
_ASSETS: dict[str, tuple[Path, str]] = {
    "app.js": (_STATIC / "app.js", "text/javascript"),
    "uq.js": (_STATIC / "uq.js", "text/javascript"),
    "style.css": (_STATIC / "style.css", "text/css"),
    "plotly.min.js": (_PLOTLY, "text/javascript"),
}
_CSP = (
    "default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:; "
    "connect-src 'self'; font-src 'self' data:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'; "
    "form-action 'self'"
)
_PAGE_HEADERS = {
    "Content-Security-Policy": _CSP,
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-cache",
}


@router.get("/", response_class=HTMLResponse)
async def page() -> Response:
    """The web page (one HTML document; the views are client-side); its choices come from the API's own lists."""
    text = (_STATIC / "index.html").read_text(encoding="utf-8")
    for slot, names in (("PRESETS", preset_names()), ("KERNELS", get_args(Kernel)), ("MARGINALS", get_args(Marginal))):
        text = text.replace(f"<!--{slot}-->", "".join(f"<option>{html.escape(name)}</option>" for name in names))
    return HTMLResponse(text, headers=_PAGE_HEADERS)


@router.get("/ui")
async def page_alias() -> RedirectResponse:
    """``/ui`` is the same page."""
    return RedirectResponse("/", status_code=307)


@dataclass(frozen=True)
class _Asset:
    body: bytes
    gzipped: bytes
    etag: str


@functools.cache
def _load(name: str) -> _Asset:
    """An asset's bytes, gzip-compressed once (plotly.min.js: 4.8 MB, 1.4 MB compressed)."""
    body = _ASSETS[name][0].read_bytes()
    return _Asset(body=body, gzipped=gzip.compress(body, 6, mtime=0), etag=hashlib.sha256(body).hexdigest()[:32])


@router.get("/ui/static/{name}")
async def asset(name: str, request: Request) -> Response:
    """A file of the page: its script, its style sheet, or the plotting library (gzip when accepted)."""
    if name not in _ASSETS:
        raise ApiError(404, f"no asset {name!r}")
    found = await run_in_threadpool(_load, name)
    gzipped = "gzip" in request.headers.get("accept-encoding", "")
    etag = f'"{found.etag}{"-gz" if gzipped else ""}"'
    headers = {**_PAGE_HEADERS, "ETag": etag, "Vary": "Accept-Encoding"}
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    if gzipped:
        headers["Content-Encoding"] = "gzip"
    return Response(found.gzipped if gzipped else found.body, media_type=_ASSETS[name][1], headers=headers)


@dataclass(frozen=True)
class _AnalysisWithPressure:
    """An analysis object and its pressure map; ``to_dict`` as the service's results have."""

    analysis: dict[str, Any]
    pressure: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"analysis": self.analysis, "pressure": self.pressure}


def _analysis_with_pressure(
    params: ModelParams,
    *,
    mu: float,
    modulus_pa: np.ndarray | None,
    tolerance: float,
    stop_token: str | None = None,
) -> _AnalysisWithPressure:
    """The analysis and its contact pressure map (MPa, rows along z, columns along x); runs on a worker."""
    check_stop_token(stop_token)
    result = analyse(params, mu=mu, modulus_pa=modulus_pa, tolerance=tolerance)
    pressure = {
        "x_mm": (params.column_x_m * 1e3).round(6).tolist(),
        "z_mm": ((np.arange(params.nz) + 0.5) * params.dz_m * 1e3).round(6).tolist(),
        "pressure_mpa": np.round(result.equilibrium.pressure_pa / 1e6, 6).tolist(),
    }
    return _AnalysisWithPressure(analysis=result.to_dict(), pressure=pressure)


@router.post("/ui/api/analysis")
async def analysis_with_map(
    body: AnalysisCreate, request: Request, key: CurrentKey, settings: SettingsDep, manager: ManagerDep
) -> Response:
    """``POST /v1/analyses`` and the contact pressure map of its equilibrium (the page's analysis view).

    The same preparation, worker call, limits (concurrency cap, time limit, dropped when the client
    has gone) and error handling as ``POST /v1/analyses``.
    """
    params, modulus = await run_in_threadpool(analyses._prepare, body, settings)
    return await analyses._run(
        manager.sync,
        _analysis_with_pressure,
        params,
        mu=body.mu,
        modulus_pa=modulus,
        tolerance=body.tolerance,
        disconnected=request.is_disconnected,
        stoppable=True,
    )
