"""The web page's uncertainty view in Debian's headless chromium (the fixtures of :mod:`.test_web`)."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from .test_web import GIVE_UP_S, By, Select, Site, WebDriver, browser, fill, page, shot, sign_in, site, wait_visible

__all__ = ["browser", "page", "site"]  # the module fixtures, used by name

pytestmark = [pytest.mark.service, pytest.mark.browser]


def _api_result(site: Site, body: dict[str, Any]) -> dict[str, Any]:
    job = site.api.post("/v1/uq", json=body).json()
    deadline = time.monotonic() + GIVE_UP_S
    while (status := site.api.get(f"/v1/uq/{job['id']}").json())["status"] not in ("succeeded", "failed"):
        assert time.monotonic() < deadline, status
        time.sleep(0.1)
    assert status["status"] == "succeeded", status
    result: dict[str, Any] = site.api.get(f"/v1/uq/{job['id']}/result").json()
    return result


def test_uq_view_shows_inputs_probability_and_sobol_bars(site: Site, page: WebDriver) -> None:
    sign_in(page, site)
    page.find_element(By.CSS_SELECTOR, "nav a[data-view='uq']").click()
    wait_visible(page, "#uq-form")
    Select(page.find_element(By.CSS_SELECTOR, "#uq-method")).select_by_visible_text("sobol")
    fill(page, "#uq-samples", "64")
    fill(page, "#uq-seed", "3")
    # the text, not a parsed object: the order of the inputs is the order of the draws
    spec = json.loads(page.execute_script("return document.getElementById('uq-spec').value"))
    page.find_element(By.CSS_SELECTOR, "#uq-submit").click()
    wait_visible(page, "#uq-sobol-plot")
    expected = _api_result(site, {"spec": spec, "method": "sobol", "samples": 64, "seed": 3})
    rows = [
        [td.text for td in tr.find_elements(By.TAG_NAME, "td")]
        for tr in page.find_elements(By.CSS_SELECTOR, "#uq-inputs tbody tr")
    ]
    assert rows == [
        ["mu", "uniform (low 0.25, high 0.35)"],
        ["disc_damping_ratio", "uniform (low 0, high 0.01)"],
    ]
    probability = page.find_element(By.CSS_SELECTOR, "#uq-probability").text
    assert float(probability.split()[0]) == pytest.approx(expected["probability"], rel=1e-3, abs=1e-12)
    assert "95 % interval" in probability
    traces = page.execute_script(
        "return document.getElementById('uq-sobol-plot').data.map(t => ({name: t.name, x: t.x, y: t.y}))"
    )
    assert [t["name"] for t in traces] == ["first order", "total"]
    for trace, which in zip(traces, ("first", "total"), strict=True):
        assert trace["x"] == list(expected[which])
        assert trace["y"] == [expected[which][n]["value"] for n in expected[which]]
    shot(page, site, "uq-sobol")
