"""The compose stack, end to end, without Docker: each container becomes a host process.

Every process runs exactly the command and environment that docker/compose.yaml (interpolated with
docker/.env.example, the image's ``ENV`` underneath) gives its container, with three translations a
host needs and nothing else:

- service hostnames (``postgres``, ``dask-scheduler``, ...) become ``127.0.0.1``, and the
  all-interfaces bind ``0.0.0.0`` of a container becomes ``127.0.0.1``;
- the ``postgres`` container is the temporary cluster of ``tests/support/postgres.py``, with the
  compose file's user, password and database, so ``postgres:5432`` becomes its loopback port;
- a program the Dockerfile copies into the image (``squeal-healthcheck``) runs from the repository,
  every other program from this virtual environment (the image's ``/opt/venv``).

The stack's own variables choose free ports (SQUEAL_PORT, DASK_SCHEDULER_PORT, DASK_HTTP_PORT) and a
small SQUEAL_CHUNK_SAMPLES so that the study is spread over both workers. Services start in
``depends_on`` order, each waiting for its dependencies' health checks (run as Docker runs them);
the API key is created with the command docs/deploy.md documents; a study goes in over HTTP and
its result must equal ``squeal_model.run_study`` for each grid point.
"""

from __future__ import annotations

import os
import re
import shlex
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import psutil
import psycopg
import pytest
from psycopg import sql
from sqlalchemy.engine import make_url

from squeal_model import StudyPoint, make_params, run_study
from tests.support.postgres import free_port, temporary_postgres
from tests.support.waiting import GUARD_S

from .definitions import COMPOSE, DOCKERFILE, ENV_EXAMPLE, ROOT, load_compose, parse_dockerfile, read_env_file

pytestmark = pytest.mark.docker

VENV_BIN = Path(sys.executable).parent
LOOPBACK = "127.0.0.1"
WORKERS = 2
DEPLOY_DOC = ROOT / "docs" / "deploy.md"
STUDY: dict[str, Any] = {
    "grid": {"mu": [0.25, 0.35], "sigma_mpa": [20.0], "patch_mm": [2.0]},
    "samples": 4096,
    "seed": 20140612,
}
CHUNK_SAMPLES = 1024  # 4 chunks per grid point, 8 in all, for two workers


@dataclass
class Container:
    """A host process standing in for one container of a service."""

    service: str
    replica: int
    argv: list[str]
    env: dict[str, str]
    log: Path
    process: subprocess.Popen[bytes]

    def tail(self, lines: int = 40) -> str:
        text = self.log.read_text(errors="replace").splitlines()[-lines:]
        return f"--- {self.service}-{self.replica}: {shlex.join(self.argv)}\n" + "\n".join(text)


class HostStack:
    """Runs the services of a parsed compose file as host processes (see the module docstring)."""

    def __init__(self, compose: dict[str, Any], postgres_port: int, workdir: Path) -> None:
        self.services: dict[str, dict[str, Any]] = compose["services"]
        self.postgres_port = postgres_port
        self.workdir = workdir
        runtime = parse_dockerfile(DOCKERFILE)[-1]
        self.image_env = {k: v for k, v in runtime.env().items() if k != "PATH"}
        self.image_files = {dest: ROOT / sources[0] for _, dest, sources in runtime.copies() if len(sources) == 1}
        self.containers: list[Container] = []
        names = "|".join(re.escape(name) for name in sorted(self.services, key=len, reverse=True))
        self._hostname = re.compile(rf"(?<=[/@])({names})(?::(\d+))?(?=[/:]|$)")

    # --- translations ------------------------------------------------------------------------

    def localise(self, text: str) -> str:
        """Service hostnames and ``0.0.0.0`` to loopback; ``postgres:5432`` to the test cluster."""

        def host(match: re.Match[str]) -> str:
            name, port = match[1], match[2]
            if name == "postgres":
                assert port in (None, "5432"), f"PostgreSQL listens on 5432 in its container, not {port}"
                return f"{LOOPBACK}:{self.postgres_port}"
            return LOOPBACK if port is None else f"{LOOPBACK}:{port}"

        return self._hostname.sub(host, text.replace("0.0.0.0", LOOPBACK))

    def program(self, argv: list[str]) -> list[str]:
        """The host argv of an in-image command."""
        head, *rest = [self.localise(a) for a in argv]
        for dest, source in self.image_files.items():
            if head in (dest, Path(dest).name) and dest.startswith("/usr/local/bin/"):
                return [sys.executable, str(source), *rest]
        executable = VENV_BIN / head
        assert executable.exists(), f"{head!r} is not installed in the image's environment ({VENV_BIN})"
        return [str(executable), *rest]

    def environment(self, service: str) -> dict[str, str]:
        """What the container's processes see: the image ``ENV`` under the service's ``environment``."""
        container = {**self.image_env, **self.services[service]["environment"]}
        host = {k: v for k, v in os.environ.items() if not k.startswith(("SQUEAL_", "DASK_"))}
        host["PATH"] = f"{VENV_BIN}{os.pathsep}{os.environ.get('PATH', '')}"
        return {**host, **{k: self.localise(v) for k, v in container.items()}}

    # --- lifecycle ---------------------------------------------------------------------------

    def start(self, service: str, replicas: int = 1) -> None:
        spec = self.services[service]
        for dependency, condition in spec.get("depends_on", {}).items():
            assert condition["condition"] == "service_healthy", (service, dependency, condition)
            self.wait_healthy(dependency)
        for replica in range(1, replicas + 1):
            home = self.workdir / f"{service}-{replica}"
            home.mkdir()
            log = home / "log.txt"
            argv = self.program(spec["command"])
            env = self.environment(service) | {"HOME": str(home)}
            with log.open("wb") as out:
                process = subprocess.Popen(
                    argv, cwd=home, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
                )
            self.containers.append(Container(service, replica, argv, env, log, process))

    def run(self, service: str, argv: list[str], timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
        """``docker compose run --rm SERVICE ARGV...``: the service's environment, another command."""
        home = self.workdir / f"{service}-run-{len(self.containers)}"
        home.mkdir()
        env = self.environment(service) | {"HOME": str(home)}
        return subprocess.run(self.program(argv), cwd=home, env=env, capture_output=True, text=True, timeout=timeout_s)

    def healthy(self, service: str) -> bool:
        """Run the service's health check in each of its containers (as Docker does); all must pass."""
        test = self.services[service]["healthcheck"]["test"]
        assert test[0] == "CMD", f"{service}: only exec-form health checks run on the host"
        replicas = [c for c in self.containers if c.service == service]
        assert replicas, f"{service} was never started"
        for container in replicas:
            if container.process.poll() is not None:
                raise AssertionError(f"{service} exited with {container.process.returncode}\n{self.tails()}")
            check = subprocess.run(
                self.program(test[1:]), env=container.env, cwd=container.log.parent, capture_output=True, timeout=30
            )
            if check.returncode != 0:
                return False
        return True

    def wait_healthy(self, service: str, timeout_s: float = GUARD_S) -> None:
        if service == "postgres":
            return  # the test cluster is up (pg_ctl -w) before anything starts
        deadline = time.monotonic() + timeout_s
        while not self.healthy(service):
            if time.monotonic() > deadline:
                raise AssertionError(f"{service} not healthy after {timeout_s} s\n{self.tails()}")
            time.sleep(0.5)

    def tails(self) -> str:
        return "\n".join(c.tail() for c in self.containers)

    def listening(self) -> set[tuple[str, str, int]]:
        """``(service, ip, port)`` of every TCP socket the stack's processes (and children) listen on."""
        found = set()
        for container in self.containers:
            try:
                root = psutil.Process(container.process.pid)
                processes = [root, *root.children(recursive=True)]
            except psutil.NoSuchProcess:
                continue
            for process in processes:
                try:
                    connections = process.net_connections(kind="tcp")
                except psutil.Error:
                    continue
                for connection in connections:
                    if connection.status == psutil.CONN_LISTEN:
                        found.add((container.service, connection.laddr.ip, connection.laddr.port))
        return found

    def stop(self) -> None:
        for container in reversed(self.containers):
            if container.process.poll() is None:
                os.killpg(container.process.pid, signal.SIGTERM)
        deadline = time.monotonic() + 15
        for container in reversed(self.containers):
            try:
                container.process.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(container.process.pid, signal.SIGKILL)
                container.process.wait(timeout=10)


def start_order(services: dict[str, dict[str, Any]]) -> list[str]:
    """Services in ``depends_on`` order (a cycle is an error, as for Compose)."""
    order: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order:
            return
        assert name not in visiting, f"depends_on cycle through {name}"
        visiting.add(name)
        for dependency in services[name].get("depends_on", {}):
            visit(dependency)
        order.append(name)

    for name in services:
        visit(name)
    return order


def documented_key_command() -> tuple[str, list[str]]:
    """The service and argv of ``docker compose ... run --rm SERVICE squeal-service keys create ...`` in the docs."""
    pattern = re.compile(
        r"docker compose(?: -f \S+)* run --rm (?P<service>[\w-]+) (?P<argv>squeal-service keys create .+)"
    )
    found = [m for line in DEPLOY_DOC.read_text().splitlines() if (m := pattern.search(line.strip()))]
    assert found, f"{DEPLOY_DOC} documents no `docker compose run --rm api squeal-service keys create` command"
    return found[0]["service"], shlex.split(found[0]["argv"])


@pytest.fixture
def stack(tmp_path: Path) -> Iterator[HostStack]:
    env = read_env_file(ENV_EXAMPLE) | {
        "SQUEAL_PORT": str(free_port()),
        "DASK_SCHEDULER_PORT": str(free_port()),
        "DASK_HTTP_PORT": str(free_port()),
        "SQUEAL_CHUNK_SAMPLES": str(CHUNK_SAMPLES),
    }
    compose = load_compose(COMPOSE, env)
    pg = compose["services"]["postgres"]["environment"]
    with temporary_postgres(database=pg["POSTGRES_DB"]) as admin_url:
        admin = make_url(admin_url)
        with psycopg.connect(
            host=admin.host, port=admin.port, user=admin.username, dbname=admin.database, autocommit=True
        ) as connection:
            role, db = sql.Identifier(pg["POSTGRES_USER"]), sql.Identifier(pg["POSTGRES_DB"])
            connection.execute(
                sql.SQL("CREATE ROLE {} LOGIN PASSWORD {}").format(role, sql.Literal(pg["POSTGRES_PASSWORD"]))
            )
            connection.execute(sql.SQL("ALTER DATABASE {} OWNER TO {}").format(db, role))
        host_stack = HostStack(compose, int(admin.port or 5432), tmp_path)
        try:
            yield host_stack
        finally:
            host_stack.stop()


def test_compose_stack_runs_a_study_on_postgres_and_two_dask_workers(stack: HostStack) -> None:
    # --- docker compose up -d --scale dask-worker=2 --wait
    for service in start_order(stack.services):
        if service != "postgres":
            stack.start(service, replicas=WORKERS if service == "dask-worker" else 1)
    for service in stack.services:
        stack.wait_healthy(service)
    api_env = stack.services["api"]["environment"]
    assert api_env["SQUEAL_RUNNER"] == "dask" and api_env["SQUEAL_DATABASE_URL"].startswith("postgresql+psycopg://")
    listening = stack.listening()
    assert {ip for _, ip, _ in listening} == {LOOPBACK}, listening
    assert {s for s, _, _ in listening} >= {"api", "dask-scheduler", "dask-worker"}

    # --- docker compose run --rm api squeal-service keys create --name admin
    service, argv = documented_key_command()
    created = stack.run(service, argv)
    assert created.returncode == 0, created.stderr
    key = created.stdout.strip().splitlines()[-1]

    scheduler = stack.services["dask-scheduler"]["command"]
    scheduler_http = "http://" + stack.localise(scheduler[scheduler.index("--dashboard-address") + 1])
    with httpx.Client(base_url=f"http://{LOOPBACK}:{api_env['SQUEAL_PORT']}", timeout=30) as http:
        assert http.get("/readyz").status_code == 200, stack.tails()
        auth = {"Authorization": f"Bearer {key}"}
        response = http.post("/v1/studies", json=STUDY, headers=auth)
        assert response.status_code in (201, 202), response.text
        study_id = response.json()["id"]
        deadline = time.monotonic() + GUARD_S
        while (status := http.get(f"/v1/studies/{study_id}", headers=auth).json())["status"] in ("queued", "running"):
            assert time.monotonic() < deadline, f"study still {status['status']} after {GUARD_S:.0f} s\n{stack.tails()}"
            time.sleep(0.25)
        assert status["status"] == "succeeded", f"{status}\n{stack.tails()}"
        result = http.get(f"/v1/studies/{study_id}/result", headers=auth)
        assert result.status_code == 200, result.text
        points = result.json()["points"]

    # --- the same numbers as the library
    params = make_params("paper")
    grid = STUDY["grid"]
    expected = [(mu, sigma, patch) for mu in grid["mu"] for sigma in grid["sigma_mpa"] for patch in grid["patch_mm"]]
    assert [(p["mu"], p["sigma_mpa"], p["patch_mm"]) for p in points] == expected
    for point, (mu, sigma_mpa, patch_mm) in zip(points, expected, strict=True):
        reference = run_study(
            params,
            StudyPoint(
                mu=mu, sigma_pa=sigma_mpa * 1e6, patch_m=patch_mm * 1e-3, n_samples=STUDY["samples"], seed=STUDY["seed"]
            ),
        ).to_dict()
        assert (point["correlation_mm"], point["kernel"], point["marginal"]) == (None, None, "truncnormal")
        coords = ("mu", "sigma_mpa", "patch_mm", "correlation_mm", "kernel", "marginal")
        got = {k: v for k, v in point.items() if k not in coords}
        assert got == reference, (mu, sigma_mpa, patch_mm)

    # --- the samples ran on the Dask workers, not in the API process
    metrics = httpx.get(f"{scheduler_http}/metrics", timeout=10).text
    finished = re.findall(
        r'^dask_scheduler_prefix_state_totals_total\{state="memory",task_prefix_name="([^"]+)"\} (\S+)$', metrics, re.M
    )
    chunks = len(points) * -(-int(STUDY["samples"]) // CHUNK_SAMPLES)
    assert finished and max(float(count) for _, count in finished) >= chunks, finished
    workers = re.findall(r'^dask_scheduler_workers\{state="[^"]+"\} (\S+)$', metrics, re.M)
    assert sum(float(n) for n in workers) == WORKERS, workers
