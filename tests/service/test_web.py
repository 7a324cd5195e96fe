"""The web page end to end: a real ``squeal-service serve`` and Debian's headless chromium (selenium).

Screenshots of every scenario are kept as test artefacts in ``$SQUEAL_TEST_ARTEFACTS/web`` (default
``tmp/artefacts/web`` in the repository; the path is printed when the module starts, ``pytest -s``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.support.postgres import free_port
from tests.support.servers import ServiceProcess, create_key, service_process, venv_bin
from tests.support.waiting import until

pytestmark = [pytest.mark.service, pytest.mark.browser]

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
SMALL = {"nx": 30, "nz": 20}
REPO = Path(__file__).resolve().parents[2]

webdriver = pytest.importorskip("selenium.webdriver")
from selenium.webdriver.chrome.service import Service  # noqa: E402
from selenium.webdriver.common.action_chains import ActionChains  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.webdriver.remote.webdriver import WebDriver  # noqa: E402
from selenium.webdriver.remote.webelement import WebElement  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402


def require_browser() -> None:
    missing = [p for p in (CHROMIUM, CHROMEDRIVER) if not os.access(p, os.X_OK)]
    if missing:
        reason = f"{', '.join(missing)} not installed (apt-get install chromium chromium-driver)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"CI=true but {reason}")
        pytest.skip(reason)


@dataclass
class Site:
    """The server, its API key, a signed-in API client and the artefact and download directories."""

    server: ServiceProcess
    env: dict[str, str]
    key: str
    api: httpx.Client
    artefacts: Path
    downloads: Path

    @property
    def url(self) -> str:
        return self.server.url


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    require_browser()
    artefacts = Path(os.environ.get("SQUEAL_TEST_ARTEFACTS", REPO / "tmp" / "artefacts")) / "web"
    shutil.rmtree(artefacts, ignore_errors=True)
    artefacts.mkdir(parents=True)
    print(f"\nweb page screenshots: {artefacts}")
    tmp = tmp_path_factory.mktemp("web")
    env = {
        "SQUEAL_DATABASE_URL": f"sqlite:///{tmp / 'service.db'}",
        "SQUEAL_RUNNER": "process",
        "SQUEAL_WORKERS": "2",
        "SQUEAL_MAX_RUNNING_PER_KEY": "100",
        "SQUEAL_LOG_LEVEL": "warning",
    }
    key = create_key(env, "web")
    with (
        service_process(env, tmp / "server.log") as server,
        httpx.Client(base_url=server.url, headers={"Authorization": f"Bearer {key}"}, timeout=GIVE_UP_S) as api,
    ):
        yield Site(server=server, env=env, key=key, api=api, artefacts=artefacts, downloads=tmp / "downloads")


@pytest.fixture(scope="module")
def browser(site: Site, tmp_path_factory: pytest.TempPathFactory) -> Iterator[WebDriver]:
    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    profile = tmp_path_factory.mktemp("chromium-profile")
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-dev-shm-usage",
        f"--user-data-dir={profile}",
        "--window-size=1280,1000",
    ):
        options.add_argument(flag)
    site.downloads.mkdir(exist_ok=True)
    options.add_experimental_option(
        "prefs", {"download.default_directory": str(site.downloads), "download.prompt_for_download": False}
    )
    driver = webdriver.Chrome(service=Service(executable_path=CHROMEDRIVER), options=options)
    try:
        driver.execute_cdp_cmd(
            "Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(site.downloads)}
        )
        yield driver
    finally:
        driver.quit()


@pytest.fixture
def page(site: Site, browser: WebDriver) -> Iterator[WebDriver]:
    """The page in a fresh, signed-out state."""
    browser.set_window_size(1280, 1000)
    browser.get(f"{site.url}/")
    browser.execute_script("sessionStorage.clear(); localStorage.clear();")
    browser.get(f"{site.url}/#/signin")
    wait_visible(browser, "#signin-key")
    yield browser
    with_network(browser, blocked=[])


# ------------------------------------------------------------------ helpers


# How long a wait may last before the test gives up. Every wait is on a state of the page, so this only
# bounds a failing run: a loaded CI machine (load 10, two CPU burners) took more than 30 s for a sweep.
GIVE_UP_S = 900.0


def wait(driver: WebDriver, cond: Callable[[WebDriver], Any], timeout: float = GIVE_UP_S, what: str = "") -> Any:
    return WebDriverWait(driver, timeout, poll_frequency=0.05).until(cond, what)


def wait_visible(driver: WebDriver, css: str, timeout: float = GIVE_UP_S) -> WebElement:
    found: WebElement = wait(
        driver,
        lambda d: next((e for e in d.find_elements(By.CSS_SELECTOR, css) if e.is_displayed()), False),
        timeout,
        f"{css} visible",
    )
    return found


def text(driver: WebDriver, css: str) -> str:
    return str(driver.find_element(By.CSS_SELECTOR, css).text)


def fill(driver: WebDriver, css: str, value: str) -> None:
    field = driver.find_element(By.CSS_SELECTOR, css)
    field.clear()
    field.send_keys(value)


def run_cli(site: Site, *args: str) -> str:
    done = subprocess.run(
        [venv_bin("squeal-service"), *args],
        env={**os.environ, **site.env},
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return done.stdout


def shows(css: str, value: str) -> Callable[[WebDriver], bool]:
    return lambda d: text(d, css) == value


def fill_all(driver: WebDriver, values: dict[str, str]) -> None:
    for css, value in values.items():
        fill(driver, css, value)


def sign_in(driver: WebDriver, site: Site) -> None:
    fill(driver, "#signin-key", site.key)
    driver.find_element(By.CSS_SELECTOR, "#signin-submit").click()
    wait_visible(driver, "#view-studies")


def shot(driver: WebDriver, site: Site, name: str) -> Path:
    """Screenshot of the whole page (the window grown to the page's height)."""
    width = driver.execute_script("return window.innerWidth")
    height = driver.execute_script("return Math.max(document.body.scrollHeight, 600)")
    driver.set_window_size(max(width, 320), min(height + 120, 4000))
    time.sleep(0.3)
    path = site.artefacts / f"{name}.png"
    driver.save_screenshot(str(path))
    return path


def with_network(driver: WebDriver, blocked: list[str]) -> None:
    driver.execute_cdp_cmd("Network.enable", {})
    driver.execute_cdp_cmd("Network.setBlockedURLs", {"urls": blocked})


def submit_api(site: Site, samples: int, *, params: dict[str, Any] | None = None, **grid: list[float]) -> str:
    body = {
        "params": SMALL if params is None else params,
        "grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0], **grid},
        "samples": samples,
        "seed": 3,
    }
    r = site.api.post("/v1/studies", json=body)
    assert r.status_code == 202, r.text
    return str(r.json()["id"])


def all_studies(site: Site) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    cursor = None
    while True:
        q: dict[str, Any] = {"limit": 100, **({"cursor": cursor} if cursor else {})}
        page = site.api.get("/v1/studies", params=q).json()
        out += page["data"]
        cursor = page["next_cursor"]
        if not cursor:
            return out


def compute(site: Site, path: str, body: dict[str, Any]) -> dict[str, Any]:
    """A synchronous request's answer; a ``429`` (the cap full, e.g. with figures still rendering) waits for a slot."""
    while (r := site.api.post(path, json=body)).status_code == 429:
        until(lambda: sync_running(site) < 1, "a free synchronous slot", guard_s=GIVE_UP_S)
    assert r.status_code == 200, r.text
    answer: dict[str, Any] = r.json()
    return answer


def stored_samples(site: Site, sid: str) -> int:
    """Samples of the study the service has stored (its API's progress)."""
    return int(site.api.get(f"/v1/studies/{sid}").json()["progress"]["done"])


def api_wait(site: Site, sid: str, status: str, timeout: float = GIVE_UP_S) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        study: dict[str, Any] = site.api.get(f"/v1/studies/{sid}").json()
        if study["status"] == status:
            return study
        assert time.monotonic() < deadline, study
        time.sleep(0.1)


# ------------------------------------------------------------------ scenarios


def test_the_page_and_every_asset_come_from_the_service(site: Site, page: WebDriver) -> None:
    r = httpx.get(f"{site.url}/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    assert httpx.get(f"{site.url}/ui", follow_redirects=True).text == r.text
    assert httpx.get(f"{site.url}/ui/static/nothing.js").status_code == 404
    wait(page, lambda d: d.execute_script("return typeof Plotly !== 'undefined'"), what="plotly loaded")
    resources = page.execute_script("return performance.getEntriesByType('resource').map(e => e.name)")
    assert any(u.endswith("/ui/static/plotly.min.js") for u in resources)
    assert resources and all(u.startswith(site.url + "/") for u in resources), resources
    # nothing in the page or its own files names another host
    for path in ("/", "/ui/static/app.js", "/ui/static/style.css"):
        assert "http://" not in httpx.get(f"{site.url}{path}").text.replace(site.url, "")
        assert "https://" not in httpx.get(f"{site.url}{path}").text


def test_sign_in_with_a_wrong_key_shows_the_401_then_sign_in_and_out(site: Site, page: WebDriver) -> None:
    assert not page.find_element(By.CSS_SELECTOR, "#nav").is_displayed()
    fill(page, "#signin-key", "sq_not-a-key")
    page.find_element(By.CSS_SELECTOR, "#signin-key").send_keys(Keys.ENTER)  # the keyboard submits the form
    wait(page, lambda d: "401" in text(d, "#signin-error"), what="401 shown")
    assert text(page, "#signin-error") == "401: unknown API key"
    assert page.find_element(By.CSS_SELECTOR, "#signin-key").get_attribute("aria-invalid") == "true"
    assert page.execute_script("return sessionStorage.length") == 0
    shot(page, site, "web-signin-wrong-key")

    page.set_window_size(1280, 1000)
    sign_in(page, site)
    storage = page.execute_script("return [sessionStorage.getItem('squeal.apiKey'), localStorage.length]")
    assert storage == [site.key, 0]
    assert page.find_element(By.CSS_SELECTOR, "#nav").is_displayed()
    cookies = page.get_cookies()
    assert cookies == []

    page.find_element(By.CSS_SELECTOR, "#sign-out").click()
    wait_visible(page, "#view-signin")
    assert page.execute_script("return sessionStorage.length") == 0
    assert text(page, "#signin-error") == "Signed out."

    # a key revoked during the session (`squeal-service keys revoke`) signs the tab out with the API's 401
    other = create_key(site.env, "revoked-during-session")
    fill(page, "#signin-key", other)
    page.find_element(By.CSS_SELECTOR, "#signin-submit").click()
    wait_visible(page, "#view-studies")
    listing = run_cli(site, "keys", "list").splitlines()
    key_id = next(line.split("\t")[0] for line in listing if "\trevoked-during-session\t" in line)
    run_cli(site, "keys", "revoke", key_id)
    time.sleep(2.5)  # the server's key cache lives 2 s
    page.find_element(By.CSS_SELECTOR, "#studies-refresh").click()
    wait_visible(page, "#view-signin")
    refused = httpx.get(f"{site.url}/v1/studies", headers={"Authorization": f"Bearer {other}"})
    assert refused.status_code == 401
    assert text(page, "#signin-error") == f"Signed out: {refused.json()['detail']}"
    assert page.execute_script("return sessionStorage.length") == 0


def test_validation_errors_of_the_api_appear_next_to_their_fields(site: Site, page: WebDriver) -> None:
    before = len(all_studies(site))
    sign_in(page, site)
    page.get(f"{site.url}/#/new")
    wait_visible(page, "#study-form")
    fill_all(
        page,
        {
            "#study-mu": "0.3, abc",
            "#study-samples": "0",
            "#study-params": "nx = 30\nno_such_parameter = 1",
        },
    )
    page.find_element(By.CSS_SELECTOR, "#study-submit").click()
    wait(page, lambda d: text(d, "#study-samples-error") != "", what="samples error")
    # the API's own messages (pydantic's), next to the field they name
    assert text(page, "#study-samples-error") == "Input should be greater than or equal to 1"
    assert text(page, "#study-mu-error").startswith("item 2: Input should be a valid number")
    invalid = [e.get_attribute("id") for e in page.find_elements(By.CSS_SELECTOR, "[aria-invalid='true']")]
    assert set(invalid) == {"study-mu", "study-samples"}
    assert page.switch_to.active_element.get_attribute("id") in invalid
    shot(page, site, "web-new-study-errors")

    page.set_window_size(1280, 1000)
    fill(page, "#study-mu", "0.3")
    fill(page, "#study-samples", "10")
    page.find_element(By.CSS_SELECTOR, "#study-submit").click()
    # an error of the model (unknown parameter), also next to its field
    wait(page, lambda d: "no_such_parameter" in text(d, "#study-params-error"), what="params error")
    assert text(page, "#study-samples-error") == ""
    assert len(all_studies(site)) == before


def test_submit_watch_progress_to_completion_open_the_plot_and_download_the_csv(site: Site, page: WebDriver) -> None:
    before = {s["id"] for s in all_studies(site)}
    sign_in(page, site)
    page.get(f"{site.url}/#/new")
    wait_visible(page, "#study-form")
    # paper resolution, 2 points x 65536 samples (128 chunks of 1024 on 2 workers: some seconds)
    fill_all(
        page,
        {
            "#study-params": "",
            "#study-mu": "0.3",
            "#study-sigma": "300 1000",
            "#study-patch": "2",
            "#study-samples": "65536",
            "#study-seed": "7",
        },
    )
    ActionChains(page).double_click(page.find_element(By.CSS_SELECTOR, "#study-submit")).perform()
    wait(page, lambda d: "#/studies/" in d.current_url, what="study page")
    sid = page.current_url.rsplit("/", 1)[1]
    seen: list[tuple[float, str]] = []
    deadline = time.monotonic() + GIVE_UP_S
    while time.monotonic() < deadline:
        value, status = page.execute_script(
            "const b = document.querySelector('#study-progress');"
            "return [b.value / b.max, document.querySelector('#study-status').textContent]"
        )
        if not seen or seen[-1] != (value, status):
            seen.append((value, status))
            if 0 < value < 1 and len([s for s in seen if 0 < s[0] < 1]) == 1:
                shot(page, site, "web-study-running")
                page.set_window_size(1280, 1000)
        if status == "succeeded":
            break
        time.sleep(0.05)
    assert seen[-1] == (1.0, "succeeded"), seen
    fractions = [v for v, _ in seen]
    assert fractions == sorted(fractions) and any(0 < v < 1 for v in fractions), seen
    # the double click made one study
    assert {s["id"] for s in all_studies(site)} - before == {sid}

    result = site.api.get(f"/v1/studies/{sid}/result").json()["points"]
    wait(page, lambda d: d.find_element(By.CSS_SELECTOR, "#study-result").is_displayed(), what="result")
    traces = "return document.querySelectorAll('#study-plot .scatterlayer .trace').length"
    wait(page, lambda d: d.execute_script(traces), what="plot drawn")
    plot = page.execute_script(
        "const p = document.getElementById('study-plot');"
        "return p.data.map(t => ({x: t.x, y: t.y, hi: t.error_y.array, lo: t.error_y.arrayminus}))"
    )
    assert len(plot) == 1  # against sigma: one line for (mu 0.3, patch 2)
    assert plot[0]["x"] == [p["sigma_mpa"] for p in result]
    assert plot[0]["y"] == [p["unstable_fraction"] for p in result]
    for p, hi, lo in zip(result, plot[0]["hi"], plot[0]["lo"], strict=True):
        assert p["unstable_fraction"] + hi == pytest.approx(p["ci95"][1])
        assert p["unstable_fraction"] - lo == pytest.approx(p["ci95"][0])
    rows = page.find_elements(By.CSS_SELECTOR, "#freq-table tbody tr")
    assert len(rows) == sum(len(p["modes"]) for p in result)
    p50 = float(rows[0].find_elements(By.TAG_NAME, "td")[8].text)
    assert p50 == pytest.approx(result[0]["modes"][0]["frequency_hz"]["p50"], rel=1e-5)
    wait(
        page,
        lambda d: d.execute_script(
            "return [...document.querySelectorAll('.figures img')].every(i => i.complete && i.naturalWidth > 100)"
        ),
        what="service figures shown",
    )
    # the other axis: against mu gives two lines (one per sigma)
    Select(page.find_element(By.CSS_SELECTOR, "#plot-x")).select_by_value("mu")
    assert page.execute_script("return document.getElementById('study-plot').data.length") == 2
    Select(page.find_element(By.CSS_SELECTOR, "#plot-x")).select_by_value("sigma_mpa")
    shot(page, site, "web-study-result")

    page.set_window_size(1280, 1000)
    target = site.downloads / f"study-{sid}.csv"
    target.unlink(missing_ok=True)
    page.find_element(By.CSS_SELECTOR, "[data-download='csv']").click()
    wait(page, lambda d: target.exists() and target.stat().st_size > 0, what="CSV downloaded")
    time.sleep(0.2)
    assert target.read_text() == site.api.get(f"/v1/studies/{sid}/result.csv").text
    png = site.downloads / f"study-{sid}-unstable-vs-patch.png"
    page.find_element(By.CSS_SELECTOR, "[data-download='unstable-vs-patch']").click()
    wait(page, lambda d: png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", what="PNG downloaded")


def test_a_study_over_correlation_lengths(site: Site, page: WebDriver) -> None:
    sign_in(page, site)
    page.get(f"{site.url}/#/new")
    wait_visible(page, "#study-form")
    assert not page.find_element(By.CSS_SELECTOR, "#study-correlation").is_displayed()
    assert not page.find_element(By.CSS_SELECTOR, "#study-kernel").is_enabled()
    Select(page.find_element(By.CSS_SELECTOR, "#study-kind")).select_by_value("correlated")
    assert not page.find_element(By.CSS_SELECTOR, "#study-patch").is_displayed()
    Select(page.find_element(By.CSS_SELECTOR, "#study-kernel")).select_by_visible_text("exponential")
    Select(page.find_element(By.CSS_SELECTOR, "#study-marginal")).select_by_visible_text("lognormal")
    fill_all(
        page,
        {
            "#study-params": "nx = 30\nnz = 20",
            "#study-mu": "0.3",
            "#study-sigma": "500",
            "#study-correlation": "1, 0",
            "#study-samples": "64",
            "#study-seed": "5",
        },
    )
    page.find_element(By.CSS_SELECTOR, "#study-submit").click()
    wait(page, lambda d: text(d, "#study-correlation-error") != "", what="correlation error")
    assert text(page, "#study-correlation-error") == "item 2: Input should be greater than or equal to 0.000001"

    fill(page, "#study-correlation", "1, 3")
    page.find_element(By.CSS_SELECTOR, "#study-submit").click()
    wait(page, lambda d: "#/studies/" in d.current_url, what="study page")
    sid = page.current_url.rsplit("/", 1)[1]
    wait(page, shows("#study-status", "succeeded"), what="correlated study finished")
    study = site.api.get(f"/v1/studies/{sid}").json()
    assert study["grid"]["correlation_mm"] == [1.0, 3.0] and study["grid"]["kernel"] == "exponential"
    assert "correlation 1, 3 mm (exponential kernel, lognormal marginal)" in text(page, "#study-facts")
    result = site.api.get(f"/v1/studies/{sid}/result").json()["points"]
    traces = "return document.querySelectorAll('#study-plot .scatterlayer .trace').length"
    wait(page, lambda d: d.execute_script(traces), what="plot drawn")
    plot = page.execute_script("return document.getElementById('study-plot').data.map(t => [t.x, t.y])")
    assert plot == [[[1.0, 3.0], [p["unstable_fraction"] for p in result]]]  # against the correlation length
    head = [h.text for h in page.find_elements(By.CSS_SELECTOR, "#freq-table thead th")]
    assert head[:3] == ["μ", "σ (MPa)", "correlation (mm)"]
    assert text(page, "[data-download='unstable-vs-patch']") == "PNG: vs correlation length"


def test_cancel_a_running_study_from_the_list(site: Site, page: WebDriver) -> None:
    sid = submit_api(site, 500_000, params={})  # paper resolution: about 12 s of work on two free cores
    sign_in(page, site)
    row_css = f"tr[data-id='{sid}']"
    wait(page, lambda d: stored_samples(site, sid) > 0, what="samples stored")
    # the workers stand still from here: the study cannot finish before the click, however slow the browser
    with site.server.frozen_workers():
        wait(page, lambda d: d.find_element(By.CSS_SELECTOR, f"{row_css} .badge").text == "running", what="running")
        wait(
            page,
            lambda d: float(d.find_element(By.CSS_SELECTOR, f"{row_css} progress").get_attribute("value") or 0) > 0,
            what="live progress in the list",
        )
        shot(page, site, "web-studies")
        page.set_window_size(1280, 1000)
        page.find_element(By.CSS_SELECTOR, f"{row_css} button.danger").click()
        wait(page, shows(f"{row_css} .badge", "cancelled"), what="cancelled")
    assert not page.find_element(By.CSS_SELECTOR, f"{row_css} button.danger").is_displayed()
    assert f"Study {sid} cancelled" in text(page, "#notice")
    assert site.api.get(f"/v1/studies/{sid}").json()["status"] == "cancelled"


def test_seven_running_studies_leave_connections_for_cancel(site: Site, page: WebDriver) -> None:
    # a browser opens six connections to a host: a stream per study would leave none for the clicks
    ids = [submit_api(site, 500_000, params={}) for _ in range(7)]
    wait(page, lambda d: stored_samples(site, ids[0]) > 0, what="the first study's samples stored")
    with site.server.frozen_workers():  # none of the seven can finish before its click
        sign_in(page, site)
        for sid in ids:
            wait_visible(page, f"tr[data-id='{sid}'] button.danger")
        for sid in ids:
            page.find_element(By.CSS_SELECTOR, f"tr[data-id='{sid}'] button.danger").click()
            wait(page, shows(f"tr[data-id='{sid}'] .badge", "cancelled"), what=f"{sid} cancelled")
    assert {site.api.get(f"/v1/studies/{sid}").json()["status"] for sid in ids} == {"cancelled"}


def test_cancel_from_the_study_page_and_progress_by_polling_without_the_stream(site: Site, page: WebDriver) -> None:
    sign_in(page, site)
    with_network(page, blocked=["*/events"])  # the SSE stream cannot be opened: the page polls
    sid = submit_api(site, 2048, params={}, sigma_mpa=[100.0, 300.0])  # paper resolution: a few seconds
    page.get(f"{site.url}/#/studies/{sid}")
    wait(page, lambda d: text(d, "#study-status") == "succeeded", what="finished by polling")
    assert "(polling)" in text(page, "#study-progress-text")
    assert "4096 of 4096 samples" in text(page, "#study-progress-text")
    with_network(page, blocked=[])

    sid = submit_api(site, 500_000, params={})
    page.get(f"{site.url}/#/studies/{sid}")
    wait(page, lambda d: stored_samples(site, sid) > 0, what="samples stored")
    with site.server.frozen_workers():  # the study cannot finish before the click
        wait(page, lambda d: text(d, "#study-status") == "running", what="running")
        page.find_element(By.CSS_SELECTOR, "#study-cancel").click()
        wait(page, lambda d: text(d, "#study-status") == "cancelled", what="cancelled")
    assert not page.find_element(By.CSS_SELECTOR, "#study-cancel").is_displayed()
    study = site.api.get(f"/v1/studies/{sid}").json()
    assert study["status"] == "cancelled"
    # how far the running point got, as the API says (partial_points)
    [partial] = study["partial_points"]
    wait(page, lambda d: "unfinished:" in text(d, "#study-progress-text"), what="the unfinished point")
    assert f"{partial['samples']['done']} of 500000 samples" in text(page, "#study-progress-text")


def showing(number: int, rows: int) -> Callable[[WebDriver], bool]:
    def check(d: WebDriver) -> bool:
        shown = len(d.find_elements(By.CSS_SELECTOR, "#studies-table tbody tr"))
        return text(d, "#studies-page") == f"Page {number}" and shown == rows

    return check


def test_the_study_page_rides_out_a_server_restart(
    site: Site, browser: WebDriver, tmp_path_factory: pytest.TempPathFactory
) -> None:
    # kill -9 the server under a running study: the stream breaks, the page polls (backing off) until a new
    # server on the same port and database answers, and the study resumes and finishes there. The first
    # server's workers are frozen once the study has stored samples: a loaded machine's browser took longer
    # to show progress than the whole study took (7 s), which then ended on the stream, before the kill.
    tmp = tmp_path_factory.mktemp("restart")
    env = {**site.env, "SQUEAL_DATABASE_URL": f"sqlite:///{tmp / 'service.db'}"}
    key = create_key(env, "restart")
    port = free_port()
    body = {"grid": {"mu": [0.3], "sigma_mpa": [300.0], "patch_mm": [2.0]}, "samples": 200 * 1024, "seed": 9}
    with service_process(env, tmp / "first.log", port=port) as first:
        client = httpx.Client(base_url=first.url, headers={"Authorization": f"Bearer {key}"}, timeout=GIVE_UP_S)
        with client:
            sid = client.post("/v1/studies", json=body).json()["id"]
            browser.get(f"{first.url}/")
            browser.execute_script(f"sessionStorage.setItem('squeal.apiKey', '{key}')")
            browser.get(f"{first.url}/#/studies/{sid}")
            wait(browser, lambda d: client.get(f"/v1/studies/{sid}").json()["progress"]["done"] > 0, what="stored")
        with first.frozen_workers():
            progress = "const p = document.querySelector('#study-progress'); return p !== null && p.value > 0"
            wait(browser, lambda d: d.execute_script(progress), what="progress on the page")
            first.kill()  # the frozen workers see their server gone once they run again, and exit
    with service_process(env, tmp / "second.log", port=port):
        wait(browser, shows("#study-status", "succeeded"), what="finished after the restart")
    assert "204800 of 204800 samples" in text(browser, "#study-progress-text")
    assert "(polling)" in text(browser, "#study-progress-text")


def test_the_list_pages_through_the_cursor(site: Site, page: WebDriver) -> None:
    for _ in range(6):
        submit_api(site, 1)
    ids = [s["id"] for s in all_studies(site)]
    assert len(ids) >= 7
    sign_in(page, site)
    Select(page.find_element(By.CSS_SELECTOR, "#studies-limit")).select_by_visible_text("5")
    shown: list[str] = []
    assert not page.find_element(By.CSS_SELECTOR, "#studies-newer").is_enabled()
    rows_css = "#studies-table tbody tr"
    for number in range(1, len(ids) // 5 + 2):
        expected = min(5, len(ids) - len(shown))
        wait(page, showing(number, expected), what=f"page {number}")
        shown += [str(r.get_attribute("data-id")) for r in page.find_elements(By.CSS_SELECTOR, rows_css)]
        older = page.find_element(By.CSS_SELECTOR, "#studies-older")
        if len(shown) == len(ids):
            assert not older.is_enabled()
            break
        older.click()
    assert shown == ids
    page.find_element(By.CSS_SELECTOR, "#studies-newer").click()
    wait(page, lambda d: text(d, "#studies-page") == f"Page {(len(ids) - 1) // 5}")


def test_analysis_view_modes_table_and_pressure_map(site: Site, page: WebDriver) -> None:
    sign_in(page, site)
    page.find_element(By.CSS_SELECTOR, "nav a[data-view='analysis']").click()
    wait_visible(page, "#analysis-form")
    fill(page, "#analysis-mu", "0.3")
    fill(page, "#analysis-params", "nx = 60\nnz = 40")
    page.find_element(By.CSS_SELECTOR, "#analysis-random").click()
    fill_all(
        page,
        {
            "#analysis-sigma": "1000",
            "#analysis-patch": "2",
            "#analysis-seed": "4",
        },
    )
    page.find_element(By.CSS_SELECTOR, "#analysis-submit").click()
    wait_visible(page, "#analysis-result")
    body = {"mu": 0.3, "params": {"nx": 60, "nz": 40}, "field": {"sigma_mpa": 1000, "patch_mm": 2, "seed": 4}}
    expected = compute(site, "/v1/analyses", body)
    rows = page.find_elements(By.CSS_SELECTOR, "#modes-table tbody tr")
    assert len(rows) == len(expected["modes"]) == 3
    for row, mode in zip(rows, expected["modes"], strict=True):
        cells = [c.text for c in row.find_elements(By.TAG_NAME, "td")]
        assert float(cells[1]) == pytest.approx(mode["frequency_hz"], rel=1e-5)
        assert cells[4] == ("yes" if mode["unstable"] else "no")
    heat = page.execute_script(
        "const d = document.getElementById('pressure-plot').data[0]; return [d.type, d.z.length, d.z[0].length,"
        " Math.max(...d.z.flat())]"
    )
    assert heat[:3] == ["heatmap", 40, 60]
    assert heat[3] == pytest.approx(expected["max_pressure_pa"] / 1e6, rel=1e-5)
    shot(page, site, "web-analysis")

    page.set_window_size(1280, 1000)
    fill(page, "#analysis-patch", "-1")
    page.find_element(By.CSS_SELECTOR, "#analysis-submit").click()
    wait(page, lambda d: text(d, "#analysis-patch-error") != "", what="patch error")
    assert text(page, "#analysis-patch-error") == "Input should be greater than 0"

    # a correlated field (spec section 11): the same modes as POST /v1/analyses with that field
    fill(page, "#analysis-patch", "2")
    Select(page.find_element(By.CSS_SELECTOR, "#analysis-kind")).select_by_value("correlated")
    assert not page.find_element(By.CSS_SELECTOR, "#analysis-patch").is_displayed()
    Select(page.find_element(By.CSS_SELECTOR, "#analysis-kernel")).select_by_visible_text("squared-exponential")
    fill(page, "#analysis-correlation", "1.5")
    page.find_element(By.CSS_SELECTOR, "#analysis-submit").click()
    # the page's request first: the service computes one synchronous request at a time here (2 workers)
    wait(page, lambda d: d.find_element(By.CSS_SELECTOR, "#analysis-submit").get_attribute("aria-busy") == "false")
    field = {"sigma_mpa": 1000, "seed": 4, "kernel": "squared-exponential", "correlation_mm": 1.5}
    expected = compute(site, "/v1/analyses", {**body, "field": {**field, "marginal": "truncnormal"}})
    first_mode = f"{expected['modes'][0]['frequency_hz']:.6g}"
    wait(page, lambda d: text(d, "#modes-table tbody tr td:nth-child(2)") == first_mode, what="correlated modes")
    assert text(page, "#analysis-patch-error") == "" and text(page, "#analysis-form-error") == ""


def test_a_transient_from_the_analysis_view_and_a_transient_studys_audible_fraction(
    site: Site, page: WebDriver
) -> None:
    sign_in(page, site)
    page.find_element(By.CSS_SELECTOR, "nav a[data-view='analysis']").click()
    wait_visible(page, "#analysis-form")
    fill(page, "#analysis-mu", "0.3")
    fill(page, "#analysis-params", "nx = 60\nnz = 40")
    page.find_element(By.CSS_SELECTOR, "#analysis-submit").click()
    wait_visible(page, "#transient-form")
    fill(page, "#transient-duration", "30")
    page.find_element(By.CSS_SELECTOR, "#transient-submit").click()
    wait_visible(page, "#transient-result")
    wait(
        page, lambda d: d.execute_script("return (document.getElementById('transient-contact-plot').data || []).length")
    )
    body = {"mu": 0.3, "params": {"nx": 60, "nz": 40}, "duration_ms": 30, "perturbation_m": 1e-9, "series_points": 2000}
    expected = compute(site, "/v1/transients", body)
    drawn = page.execute_script(
        "const a = document.getElementById('transient-plot').data,"
        " c = document.getElementById('transient-contact-plot').data;"
        " return {x: a[0].x, y: a[0].y, env_x: a[1].x, env: a[1].y, contact: c[0].y}"
    )
    y0 = expected["summary"]["equilibrium_disc_displacement_m"]
    ser, env = expected["series"], expected["envelope"]
    assert drawn["x"] == pytest.approx([t * 1e3 for t in ser["t_s"]], rel=1e-12)
    assert drawn["y"] == pytest.approx([y - y0 for y in ser["disc_displacement_m"]], rel=1e-9, abs=1e-18)
    assert drawn["env"] == env["envelope_m"] and drawn["env_x"] == pytest.approx([t * 1e3 for t in env["t_s"]])
    assert drawn["contact"] == pytest.approx([v * 1e3 for v in ser["contact_length_m"]])
    peak = expected["summary"]["first_peak_disc_displacement_m"]
    mantissa, exponent = f"{peak:.3e}".split("e")  # the page's toExponential(3)
    assert f"{mantissa}e{int(exponent)} m at" in text(page, "#transient-facts")
    shot(page, site, "web-transient")
    page.set_window_size(1280, 1000)
    # a new analysis hides the transient of the old one
    page.find_element(By.CSS_SELECTOR, "#analysis-submit").click()
    wait(page, lambda d: not d.find_element(By.CSS_SELECTOR, "#transient-result").is_displayed())

    # a transient study from the form: the audible fraction beside the unstable fraction, dashed, per group
    page.get(f"{site.url}/#/new")
    wait_visible(page, "#study-form")
    fill_all(
        page,
        {
            "#study-params": "nx = 30\nnz = 20",
            "#study-mu": "0.25 0.3",
            "#study-sigma": "300",
            "#study-patch": "2",
            "#study-samples": "16",
            "#study-seed": "3",
            "#study-transient": "20",
        },
    )
    page.find_element(By.CSS_SELECTOR, "#study-submit").click()
    wait(page, lambda d: "#/studies/" in d.current_url, what="study page")
    sid = page.current_url.rsplit("/", 1)[1]
    study = api_wait(site, sid, "succeeded")
    assert (study["transient_max_ms"], study["audible_velocity_m_per_s"]) == (20, 1e-3)
    result = site.api.get(f"/v1/studies/{sid}/result").json()["points"]
    wait(page, lambda d: d.find_element(By.CSS_SELECTOR, "#study-result").is_displayed(), what="result")
    Select(page.find_element(By.CSS_SELECTOR, "#plot-x")).select_by_value("mu")
    plot = page.execute_script(
        "return document.getElementById('study-plot').data.map(t => ({name: t.name, y: t.y, dash: t.line.dash}))"
    )
    assert [(t["name"], t["dash"]) for t in plot] == [
        ("σ = 300 MPa, patch 2 mm, unstable", "solid"),
        ("σ = 300 MPa, patch 2 mm, audible", "dash"),
    ], plot
    assert plot[0]["y"] == [p["unstable_fraction"] for p in result]
    assert plot[1]["y"] == [p["transient"]["audible_fraction"] for p in result]
    assert text(page, "#study-plot-title") == "Unstable and audible fractions (95 % intervals)"
    assert "audible above 0.001 m/s" in text(page, "#study-facts")
    shot(page, site, "web-transient-study")


def test_sweep_view_tracked_branches_and_lock_in(site: Site, page: WebDriver) -> None:
    sign_in(page, site)
    page.find_element(By.CSS_SELECTOR, "nav a[data-view='sweep']").click()
    wait_visible(page, "#sweep-form")
    fill_all(
        page,
        {
            "#sweep-start": "0.1",
            "#sweep-stop": "0.6",
            "#sweep-step": "0.02",
            "#sweep-params": "nx = 60\nnz = 40",
        },
    )
    page.find_element(By.CSS_SELECTOR, "#sweep-submit").click()
    wait_visible(page, "#sweep-result")
    body = {"mu_start": 0.1, "mu_stop": 0.6, "mu_step": 0.02, "params": {"nx": 60, "nz": 40}}
    expected = compute(site, "/v1/sweeps", body)
    traces = page.execute_script(
        "return document.getElementById('sweep-freq-plot').data.map(t => ({name: t.name, x: t.x, y: t.y}))"
    )
    assert [t["name"] for t in traces] == [b["name"].replace("_", " ") for b in expected["branches"]]
    assert len(traces) == 3
    for trace, branch in zip(traces, expected["branches"], strict=True):
        assert trace["x"] == [p["mu"] for p in expected["points"]]
        modes = [p["modes"][i] for p, i in zip(expected["points"], branch["mode_index"], strict=True)]
        assert trace["y"] == [m["frequency_hz"] for m in modes]
    assert expected["lock_in"], "the paper preset locks in between 0.1 and 0.6"
    rows = page.find_elements(By.CSS_SELECTOR, "#lockin-table tbody tr")
    assert len(rows) == len(expected["lock_in"])
    first = rows[0].find_elements(By.TAG_NAME, "td")
    assert float(first[0].text.lstrip("≤ ")) == pytest.approx(expected["lock_in"][0]["mu_start"], rel=1e-4)
    shapes = page.execute_script("return document.getElementById('sweep-freq-plot').layout.shapes.length")
    assert shapes == len(expected["lock_in"])
    shot(page, site, "web-sweep")

    page.set_window_size(1280, 1000)
    fill(page, "#sweep-step", "0")
    page.find_element(By.CSS_SELECTOR, "#sweep-submit").click()
    wait(page, lambda d: text(d, "#sweep-step-error") != "", what="step error")


def sync_running(site: Site) -> float:
    """The service's ``squeal_sync_running`` gauge: synchronous requests holding a slot."""
    lines = site.api.get("/metrics").text.splitlines()
    return float(next(line.split()[1] for line in lines if line.startswith("squeal_sync_running ")))


def test_a_sweep_refused_while_the_synchronous_cap_is_full_is_tried_again(site: Site, page: WebDriver) -> None:
    # the site's two workers give one synchronous slot (half the workers). A study page's figures render in
    # that slot: a sweep submitted meanwhile was refused with 429 and the page showed the error. Now the
    # page says it is waiting and tries again. Here an analysis holds the slot while the workers stand still.
    sign_in(page, site)
    page.find_element(By.CSS_SELECTOR, "nav a[data-view='sweep']").click()
    wait_visible(page, "#sweep-form")
    fields = {"#sweep-start": "0.25", "#sweep-stop": "0.35", "#sweep-step": "0.05", "#sweep-params": "nx = 30\nnz = 20"}
    fill_all(page, fields)
    holder = threading.Thread(
        target=httpx.post,
        args=(f"{site.url}/v1/analyses",),
        kwargs={"json": {"params": SMALL, "mu": 0.3}, "headers": site.api.headers, "timeout": GIVE_UP_S},
    )
    with site.server.frozen_workers():
        holder.start()
        wait(page, lambda d: sync_running(site) == 1, what="the slot taken")
        page.find_element(By.CSS_SELECTOR, "#sweep-submit").click()
        wait(page, lambda d: "trying again" in text(d, "#sweep-form-error"), what="the page waiting for a slot")
    holder.join()
    wait_visible(page, "#sweep-result")
    assert text(page, "#sweep-form-error") == ""
    mus = "return ((document.getElementById('sweep-freq-plot').data || [])[0] || {x: []}).x"
    assert wait(page, lambda d: d.execute_script(mus), what="the sweep drawn") == pytest.approx([0.25, 0.3, 0.35])


def test_labels_keyboard_contrast_and_a_narrow_window(site: Site, page: WebDriver) -> None:
    # keyboard only: type the key, Enter, then Tab through the navigation to "New study"
    page.find_element(By.CSS_SELECTOR, "#signin-key").send_keys(site.key, Keys.ENTER)
    wait_visible(page, "#view-studies")
    page.find_element(By.TAG_NAME, "body").send_keys(Keys.TAB)
    for _ in range(30):
        if page.switch_to.active_element.get_attribute("data-view") == "new":
            break
        page.switch_to.active_element.send_keys(Keys.TAB)
    assert page.switch_to.active_element.get_attribute("data-view") == "new"
    page.switch_to.active_element.send_keys(Keys.ENTER)
    wait_visible(page, "#study-form")

    unlabelled = page.execute_script(
        "return [...document.querySelectorAll('input, select, textarea')]"
        ".filter(e => !(e.labels && e.labels.length) && !e.getAttribute('aria-label')).map(e => e.id)"
    )
    assert unlabelled == []
    # WCAG contrast of text against its background, for the kinds of text on the page
    ratios = page.execute_script(
        """
        const lum = (c) => { const v = c.match(/[\\d.]+/g).slice(0, 3).map(Number).map(x => x / 255)
            .map(x => x <= 0.03928 ? x / 12.92 : ((x + 0.055) / 1.055) ** 2.4);
            return 0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]; };
        const bg = (e) => { for (; e; e = e.parentElement) { const c = getComputedStyle(e).backgroundColor;
            if (c !== 'rgba(0, 0, 0, 0)' && c !== 'transparent') return c; } return 'rgb(255, 255, 255)'; };
        const ratio = (e) => { const a = lum(getComputedStyle(e).color), b = lum(bg(e));
            return (Math.max(a, b) + 0.05) / (Math.min(a, b) + 0.05); };
        document.getElementById('study-mu-error').textContent = 'x';
        const sel = ['label', '.hint', '#study-mu-error', 'button', '.top h1 a', 'nav a', 'input', 'p'];
        return Object.fromEntries(sel.map(s => [s, Math.min(...[...document.querySelectorAll(s)]
            .filter(e => e.offsetParent !== null).map(ratio))]));
        """
    )
    assert all(r >= 4.5 for r in ratios.values()), ratios

    page.set_window_size(390, 900)
    for view in ("new", "analysis", "sweep", "studies"):
        page.get(f"{site.url}/#/{view}")
        wait_visible(page, f"#view-{view}")
        time.sleep(0.2)
        overflow = page.execute_script("return document.documentElement.scrollWidth - window.innerWidth")
        assert overflow <= 0, (view, overflow)
    shot(page, site, "web-narrow-studies")
