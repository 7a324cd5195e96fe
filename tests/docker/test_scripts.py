"""The image's helper scripts: docker/requirements.py and docker/healthcheck.py (squeal-healthcheck)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import ClassVar

import pytest

from tests.support.postgres import free_port
from tests.support.waiting import GUARD_S

from .definitions import DOCKER, ROOT

pytestmark = pytest.mark.docker

REQUIREMENTS = DOCKER / "requirements.py"
HEALTHCHECK = DOCKER / "healthcheck.py"


def _run(script: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(script), *args], capture_output=True, text=True, timeout=60, cwd=ROOT)


# --- requirements.py ---------------------------------------------------------------------------


def test_requirements_are_the_project_metadata() -> None:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    proc = _run(REQUIREMENTS, "pyproject.toml", "--extra", "service", "--build")
    assert proc.returncode == 0, proc.stderr
    expected = (
        project["project"]["dependencies"]
        + project["project"]["optional-dependencies"]["service"]
        + project["build-system"]["requires"]
    )
    assert proc.stdout.splitlines() == list(dict.fromkeys(expected))


def test_requirements_unknown_extra_is_a_clear_error() -> None:
    declared = ", ".join(
        sorted(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    )
    proc = _run(REQUIREMENTS, "pyproject.toml", "--extra", "servce")
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"requirements.py: error: extra 'servce' is not declared in pyproject.toml (declared: {declared})"
    )


def test_requirements_refuse_a_self_reference() -> None:
    # The test extra names the project itself ("squeal[service,fmu]"): pip would look for it on the index.
    proc = _run(REQUIREMENTS, "pyproject.toml", "--extra", "test")
    assert proc.returncode == 2
    assert "refers to the project itself" in proc.stderr


# --- healthcheck.py ----------------------------------------------------------------------------


class _Handler(BaseHTTPRequestHandler):
    routes: ClassVar[dict[str, tuple[int, bytes]]] = {}

    def do_GET(self) -> None:
        status, body = self.routes.get(self.path, (404, b"not found"))
        self.send_response(status)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, format: str, *args: object) -> None:
        pass


@pytest.fixture
def server() -> Iterator[tuple[str, dict[str, tuple[int, bytes]]]]:
    routes: ClassVar[dict[str, tuple[int, bytes]]] = {}
    handler = type("Handler", (_Handler,), {"routes": routes})
    httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{httpd.server_address[1]}", routes
    finally:
        httpd.shutdown()
        httpd.server_close()


def test_healthy_url(server: tuple[str, dict[str, tuple[int, bytes]]]) -> None:
    base, routes = server
    routes["/healthz"] = (200, b'{"status": "ok"}')
    assert _run(HEALTHCHECK, f"{base}/healthz").returncode == 0


def test_default_url_is_the_api_healthz_on_squeal_port(server: tuple[str, dict[str, tuple[int, bytes]]]) -> None:
    base, routes = server
    routes["/healthz"] = (200, b"ok")
    port = base.rsplit(":", 1)[1]
    env = {"PATH": "/usr/bin:/bin", "SQUEAL_PORT": port}
    proc = subprocess.run([sys.executable, str(HEALTHCHECK)], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_unhealthy_status_and_unreachable(server: tuple[str, dict[str, tuple[int, bytes]]]) -> None:
    base, routes = server
    routes["/healthz"] = (503, b'{"status": "unavailable"}')
    proc = _run(HEALTHCHECK, f"{base}/healthz")
    assert proc.returncode == 1
    assert proc.stderr.startswith("unhealthy: HTTP Error 503")
    closed = _run(HEALTHCHECK, "http://127.0.0.1:9/healthz")
    assert closed.returncode == 1 and closed.stderr.startswith("unhealthy: ")


def test_worker_check_fails_without_a_worker_of_this_host(tmp_path: Path) -> None:
    """A scheduler with no worker: unhealthy, saying so (the healthy case runs in test_stack.py)."""
    port, http = free_port(), free_port()
    scheduler = subprocess.Popen(
        [
            str(Path(sys.executable).parent / "dask"),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--dashboard-address",
            f"127.0.0.1:{http}",
        ],
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + GUARD_S
        while _run(HEALTHCHECK, f"http://127.0.0.1:{http}/health").returncode != 0:
            assert time.monotonic() < deadline and scheduler.poll() is None, "the scheduler did not start"
            time.sleep(0.3)
        proc = _run(HEALTHCHECK, "--dask-worker", f"tcp://127.0.0.1:{port}")
        assert proc.returncode == 1
        assert "unhealthy: no running worker of this host" in proc.stderr and "among 0 registered" in proc.stderr
    finally:
        scheduler.terminate()
        scheduler.wait(timeout=30)


def test_worker_check_of_an_unreachable_scheduler() -> None:
    proc = _run(HEALTHCHECK, "--dask-worker", f"tcp://127.0.0.1:{free_port()}")
    assert proc.returncode == 1
    assert proc.stderr.startswith("unhealthy: ")
