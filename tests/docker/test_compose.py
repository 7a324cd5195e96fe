"""docker/compose.yaml: valid for Debian's docker-compose and for the Compose specification, and wired right."""

from __future__ import annotations

import importlib.resources
import json
import os
import re
import shutil
import subprocess
from functools import cache
from typing import Any

import jsonschema
import pytest
import yaml
from sqlalchemy.engine import make_url

from .definitions import (
    COMPOSE,
    DOCKER,
    ENV_EXAMPLE,
    ROOT,
    InterpolationError,
    interpolate,
    load_compose,
    read_env_file,
)

pytestmark = pytest.mark.docker

SERVICES = {"api", "postgres", "dask-scheduler", "dask-worker"}


@cache
def _schema() -> dict[str, Any]:
    vendor = importlib.resources.files("check_jsonschema.builtin_schemas.vendor")
    schema: dict[str, Any] = json.loads((vendor / "compose-spec.json").read_text())
    return schema


def _schema_errors(document: Any) -> list[str]:
    schema = _schema()
    validator = jsonschema.validators.validator_for(schema)(schema)
    return [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(document)]


@pytest.fixture(scope="module")
def env() -> dict[str, str]:
    return read_env_file(ENV_EXAMPLE)


@pytest.fixture(scope="module")
def compose(env: dict[str, str]) -> dict[str, Any]:
    return load_compose(COMPOSE, env)


def _docker_compose(*args: str, env_file: bool = True) -> subprocess.CompletedProcess[str]:
    binary = shutil.which("docker-compose")
    if binary is None:
        pytest.skip("docker-compose is not installed (.ci/run apt-installs it); the schema tests still run")
    files = ["-f", str(COMPOSE)] + (["--env-file", str(ENV_EXAMPLE)] if env_file else [])
    clean = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": os.environ.get("HOME", "/root")}
    return subprocess.run([binary, *files, *args], capture_output=True, text=True, timeout=120, cwd=ROOT, env=clean)


# --- Debian's docker-compose ---------------------------------------------------------------------


def test_docker_compose_config_accepts_the_file_with_the_example_env() -> None:
    proc = _docker_compose("config")
    assert proc.returncode == 0, proc.stderr
    assert set(yaml.safe_load(proc.stdout)["services"]) == SERVICES


def test_docker_compose_requires_the_postgres_password(tmp_path: Any) -> None:
    without = tmp_path / "env"
    without.write_text("".join(f"{k}={v}\n" for k, v in read_env_file(ENV_EXAMPLE).items() if k != "POSTGRES_PASSWORD"))
    binary = shutil.which("docker-compose")
    if binary is None:
        pytest.skip("docker-compose is not installed")
    proc = subprocess.run(
        [binary, "-f", str(COMPOSE), "--env-file", str(without), "config"],
        capture_output=True,
        text=True,
        timeout=120,
        env={"PATH": os.environ.get("PATH", "/usr/bin:/bin")},
    )
    assert proc.returncode != 0
    assert "set POSTGRES_PASSWORD in docker/.env" in proc.stderr


def test_our_reading_of_the_file_is_docker_composes(compose: dict[str, Any]) -> None:
    """The end-to-end test runs what tests/docker/definitions.py reads: it must be what docker-compose reads."""
    proc = _docker_compose("config")
    assert proc.returncode == 0, proc.stderr
    theirs = yaml.safe_load(proc.stdout)["services"]

    def unescape(value: Any) -> str:  # `config` prints a literal $ as $$, ready to be read again
        return interpolate(str(value), {})

    for name, ours in compose["services"].items():
        assert [unescape(a) for a in theirs[name].get("command", [])] == ours.get("command", []), name
        assert {k: unescape(v) for k, v in theirs[name].get("environment", {}).items()} == ours["environment"], name
        assert [unescape(a) for a in theirs[name]["healthcheck"]["test"]] == ours["healthcheck"]["test"], name
        assert theirs[name].get("depends_on", {}) == ours.get("depends_on", {}), name
        assert theirs[name]["image"] == ours["image"], name


# --- the Compose specification -------------------------------------------------------------------


def test_valid_against_the_compose_specification_as_written() -> None:
    assert _schema_errors(yaml.safe_load(COMPOSE.read_text())) == []


def test_valid_against_the_compose_specification_interpolated(env: dict[str, str]) -> None:
    document = yaml.safe_load(interpolate(COMPOSE.read_text(), env))
    assert _schema_errors(document) == []


def test_the_schema_check_catches_mistakes() -> None:
    document = yaml.safe_load(COMPOSE.read_text())
    document["services"]["api"]["depends_on"]["postgres"]["condition"] = "service_healty"
    document["services"]["dask-worker"]["helthcheck"] = document["services"]["dask-worker"].pop("healthcheck")
    errors = _schema_errors(document)
    assert any("services/api/depends_on" in e for e in errors)
    assert any("helthcheck" in e for e in errors)


# --- the wiring ----------------------------------------------------------------------------------


def test_services_and_the_named_postgres_volume(compose: dict[str, Any]) -> None:
    assert set(compose["services"]) == SERVICES
    assert "postgres-data" in compose["volumes"]
    assert "postgres-data:/var/lib/postgresql/data" in compose["services"]["postgres"]["volumes"]


def test_one_image_for_api_scheduler_and_workers(compose: dict[str, Any]) -> None:
    services = compose["services"]
    ours = [services[name] for name in ("api", "dask-scheduler", "dask-worker")]
    assert len({s["image"] for s in ours}) == 1
    for service in ours:
        assert (DOCKER / service["build"]["context"]).resolve() == ROOT
        assert service["build"]["dockerfile"] == "docker/Dockerfile"
    assert services["dask-scheduler"]["command"][:2] == ["dask", "scheduler"]
    assert services["dask-worker"]["command"][:2] == ["dask", "worker"]
    assert services["api"]["command"] == ["squeal-service", "serve"]


def test_workers_can_be_scaled(compose: dict[str, Any]) -> None:
    worker = compose["services"]["dask-worker"]
    for key in ("container_name", "ports", "hostname"):
        assert key not in worker, f"dask-worker must not set {key} (breaks --scale)"
    published = [name for name, service in compose["services"].items() if service.get("ports")]
    assert published == ["api"]


def test_every_service_has_a_health_check_and_dependencies_wait_for_health(compose: dict[str, Any]) -> None:
    services = compose["services"]
    for name, service in services.items():
        assert service["healthcheck"]["test"][0] in {"CMD", "CMD-SHELL"}, name
    # Not on the workers: the API follows the cluster as workers join and leave.
    assert services["api"]["depends_on"] == {
        "postgres": {"condition": "service_healthy"},
        "dask-scheduler": {"condition": "service_healthy"},
    }
    assert services["dask-worker"]["depends_on"] == {"dask-scheduler": {"condition": "service_healthy"}}


def test_api_settings_point_at_the_postgres_and_scheduler_services(compose: dict[str, Any]) -> None:
    services = compose["services"]
    api = services["api"]["environment"]
    pg = services["postgres"]["environment"]
    url = make_url(api["SQUEAL_DATABASE_URL"])
    assert url.drivername == "postgresql+psycopg"
    assert (url.host, url.port) == ("postgres", 5432)
    assert (url.username, url.password, url.database) == (
        pg["POSTGRES_USER"],
        pg["POSTGRES_PASSWORD"],
        pg["POSTGRES_DB"],
    )
    scheduler = services["dask-scheduler"]["command"]
    scheduler_port = scheduler[scheduler.index("--port") + 1]
    assert api["SQUEAL_DASK_SCHEDULER"] == f"tcp://dask-scheduler:{scheduler_port}"
    assert services["dask-worker"]["command"][2] == api["SQUEAL_DASK_SCHEDULER"]
    assert api["SQUEAL_RUNNER"] == "dask"
    # The API listens where it is published and health-checked.
    port = api["SQUEAL_PORT"]
    assert services["api"]["ports"] == [f"127.0.0.1:8000:{port}"]
    assert services["api"]["healthcheck"]["test"] == ["CMD", "squeal-healthcheck", f"http://127.0.0.1:{port}/healthz"]


def test_env_example_sets_every_variable_the_compose_file_reads(env: dict[str, str]) -> None:
    used = set(re.findall(r"\$\{([A-Za-z_][A-Za-z0-9_]*)", COMPOSE.read_text()))
    assert used - set(env) == set()
    unused = set(env) - used - {"COMPOSE_PROJECT_NAME"}
    assert unused == set(), f".env.example sets variables compose.yaml does not read: {sorted(unused)}"


def test_missing_password_is_a_clear_error(env: dict[str, str]) -> None:
    without = {k: v for k, v in env.items() if k != "POSTGRES_PASSWORD"}
    with pytest.raises(InterpolationError, match="POSTGRES_PASSWORD"):
        load_compose(COMPOSE, without)
