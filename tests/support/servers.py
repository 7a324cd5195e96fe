"""Real server processes for tests: ``squeal-service serve`` and a local Dask cluster.

Everything listens on 127.0.0.1 on free ports and is stopped by the context managers
(each process is started in its own session and killed by its process-group id).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from .postgres import free_port

__all__ = [
    "ServiceProcess",
    "create_key",
    "dask_cluster",
    "dask_worker",
    "descendants",
    "pool_workers",
    "processes",
    "service_process",
    "venv_bin",
]

# How long a server may take to answer ``/healthz`` before a test gives up. The wait is on that state; this
# only bounds a failing run (a loaded CI machine imports the service's dependencies slowly).
START_GIVE_UP_S = 600.0


def venv_bin(name: str) -> str:
    """Path of a console script of the running interpreter's environment."""
    return str(Path(sys.executable).parent / name)


def processes() -> dict[int, tuple[int, str]]:
    """``pid -> (parent pid, command line)`` of every live process (from /proc)."""
    out: dict[int, tuple[int, str]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
            cmdline = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if fields[0] == "Z":  # a zombie has exited already
            continue
        out[int(entry)] = (int(fields[1]), cmdline)
    return out


def descendants(pid: int) -> dict[int, str]:
    """Every live process below ``pid`` (children, grandchildren...) with its command line."""
    procs = processes()
    found: dict[int, str] = {}
    frontier = [pid]
    while frontier:
        parent = frontier.pop()
        for child, (ppid, cmd) in procs.items():
            if ppid == parent and child not in found:
                found[child] = cmd
                frontier.append(child)
    return found


def pool_workers(server_pid: int) -> list[int]:
    """The process-pool workers of a server (not its resource tracker)."""
    return sorted(
        pid for pid, cmd in descendants(server_pid).items() if "spawn_main" in cmd and "resource_tracker" not in cmd
    )


def _stop(proc: subprocess.Popen[bytes], sig: int = signal.SIGTERM, timeout: float = 15.0) -> None:
    if proc.poll() is not None:
        return
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, sig)
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=timeout)


def create_key(env: Mapping[str, str], name: str = "test") -> str:
    """Run ``squeal-service keys create --name NAME``; return the key (the last stdout line)."""
    out = subprocess.run(
        [venv_bin("squeal-service"), "keys", "create", "--name", name],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        check=True,
        timeout=60,
    )
    return out.stdout.strip().splitlines()[-1]


@dataclass
class ServiceProcess:
    """A running ``squeal-service serve``."""

    url: str
    proc: subprocess.Popen[bytes]
    log: Path

    def kill(self) -> None:
        """``kill -9`` the server and its worker processes."""
        _stop(self.proc, signal.SIGKILL)

    def log_text(self) -> str:
        """What the server wrote so far."""
        return self.log.read_text(errors="replace")

    @contextlib.contextmanager
    def frozen_workers(self) -> Iterator[None]:
        """``SIGSTOP`` the pool's workers for the block, and any it starts meanwhile (``SIGCONT`` after it).

        A test that must act on a running study (cancel it, kill the server under it) freezes the
        workers once the study has started, so that the study cannot finish first however slowly the
        machine runs the browser. The API keeps answering. A worker the server starts in the block (a
        replacement for one it killed to stop a cancelled task) is stopped while it is still importing,
        long before it could take a task: a watcher looks every 50 ms.
        """
        stopped: set[int] = set()
        done = threading.Event()

        def freeze() -> None:
            for pid in pool_workers(self.proc.pid):
                if pid not in stopped:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGSTOP)
                    stopped.add(pid)

        def watch() -> None:
            while not done.wait(0.05):
                freeze()

        freeze()
        assert stopped, f"no pool workers below the server {self.proc.pid}"
        watcher = threading.Thread(target=watch, name="frozen-workers")
        watcher.start()
        try:
            yield
        finally:
            done.set()
            watcher.join()
            for pid in stopped:
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGCONT)


@contextlib.contextmanager
def service_process(env: Mapping[str, str], log: Path, *, port: int | None = None) -> Iterator[ServiceProcess]:
    """Start ``squeal-service serve`` on 127.0.0.1 and wait until ``/healthz`` answers."""
    port = port or free_port()
    url = f"http://127.0.0.1:{port}"
    fh = log.open("ab")
    proc = subprocess.Popen(
        [venv_bin("squeal-service"), "serve", "--host", "127.0.0.1", "--port", str(port)],
        env={**os.environ, **env},
        stdout=fh,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    server = ServiceProcess(url=url, proc=proc, log=log)
    try:
        deadline = time.monotonic() + START_GIVE_UP_S
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"squeal-service serve exited with {proc.returncode}:\n{server.log_text()}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                    break
            if time.monotonic() > deadline:
                raise RuntimeError(f"squeal-service serve did not start:\n{server.log_text()}")
            time.sleep(0.1)
        yield server
    finally:
        _stop(proc)
        fh.close()


def _start_worker(address: str, env: Mapping[str, str], out: Any) -> subprocess.Popen[bytes]:
    return subprocess.Popen(
        [
            venv_bin("dask"),
            "worker",
            address,
            "--host",
            "127.0.0.1",
            "--nthreads",
            "1",
            "--nworkers",
            "1",
            "--no-dashboard",
            "--memory-limit",
            "0",
        ],
        env=env,
        stdout=out,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )


@contextlib.contextmanager
def dask_worker(address: str) -> Iterator[None]:
    """One more ``dask worker`` (one thread) for the scheduler at ``address``; stopped on exit."""
    proc = _start_worker(address, {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}, subprocess.DEVNULL)
    try:
        yield
    finally:
        _stop(proc)


@contextlib.contextmanager
def dask_cluster(workers: int = 2, log_dir: Path | None = None) -> Iterator[str]:
    """Start ``dask scheduler`` and ``workers`` ``dask worker`` processes; yield the scheduler address."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs: list[subprocess.Popen[bytes]] = []
    out = subprocess.DEVNULL if log_dir is None else (log_dir / "dask.log").open("ab")
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    try:
        procs.append(
            subprocess.Popen(
                [
                    venv_bin("dask"),
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    str(port),
                    "--dashboard-address",
                    ":0",
                    "--no-show",
                ],
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        for _ in range(workers):
            procs.append(_start_worker(address, env, out))
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            _stop(p)
        if out is not subprocess.DEVNULL:
            out.close()  # type: ignore[union-attr]
