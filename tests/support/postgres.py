"""A throw-away PostgreSQL cluster on loopback for tests.

Usage::

    from tests.support.postgres import temporary_postgres

    with temporary_postgres() as url:  # "postgresql+psycopg://postgres@127.0.0.1:PORT/squeal_test"
        ...

or, in a ``conftest.py``, the session fixture :func:`postgres_url` (import it there).

The cluster is created with ``initdb`` in a temporary directory owned by the
``postgres`` user; ``initdb`` and ``pg_ctl`` run as that user through
``runuser -u postgres --`` when the tests run as root (PostgreSQL refuses to run
as root). It listens on 127.0.0.1 on a free port with ``trust`` authentication
and is stopped and removed afterwards. When the server binaries are missing the
caller is skipped, except under ``CI=true`` where that is a failure.
"""

from __future__ import annotations

import contextlib
import dataclasses
import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

__all__ = [
    "PostgresCluster",
    "find_postgres_bin",
    "free_port",
    "postgres_cluster",
    "postgres_url",
    "temporary_postgres",
]


def free_port() -> int:
    """Return a TCP port on 127.0.0.1 that is free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def find_postgres_bin() -> Path | None:
    """Directory holding ``initdb`` and ``pg_ctl`` (newest Debian version first), or ``None``."""
    candidates = sorted(
        glob.glob("/usr/lib/postgresql/*/bin/initdb"),
        key=lambda p: int(Path(p).parent.parent.name) if Path(p).parent.parent.name.isdigit() else 0,
        reverse=True,
    )
    if candidates:
        return Path(candidates[0]).parent
    found = shutil.which("initdb")
    return Path(found).parent if found else None


def _require_bin() -> Path:
    bindir = find_postgres_bin()
    if bindir is None:
        message = "PostgreSQL server binaries (initdb, pg_ctl) not found; install Debian's `postgresql` package"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return bindir


def _as_postgres(cmd: list[str]) -> list[str]:
    if os.geteuid() == 0:
        return ["runuser", "-u", "postgres", "--", *cmd]
    return cmd


def _run(cmd: list[str], what: str) -> None:
    proc = subprocess.run(_as_postgres(cmd), capture_output=True, text=True, timeout=120)
    if proc.returncode != 0:
        raise RuntimeError(f"{what} failed ({proc.returncode}): {proc.stdout}\n{proc.stderr}")


@dataclasses.dataclass
class PostgresCluster:
    """A running temporary cluster: its URL, and :meth:`stop` / :meth:`start` (fault tests)."""

    url: str
    bindir: Path
    data: Path
    log: Path
    options: str

    def stop(self, mode: str = "fast") -> None:
        """``pg_ctl stop -m MODE`` (``fast``: sessions are terminated, as in a database restart)."""
        _run([str(self.bindir / "pg_ctl"), "-D", str(self.data), "-m", mode, "-w", "stop"], "pg_ctl stop")

    def start(self) -> None:
        """``pg_ctl start`` again, on the same port."""
        _run(
            [str(self.bindir / "pg_ctl"), "-D", str(self.data), "-l", str(self.log), "-o", self.options, "-w", "start"],
            "pg_ctl start",
        )


@contextlib.contextmanager
def temporary_postgres(database: str = "squeal_test") -> Iterator[str]:
    """Start a temporary PostgreSQL cluster; yield an SQLAlchemy URL of a fresh database.

    Parameters
    ----------
    database
        Name of the database created in the cluster.

    Yields
    ------
    str
        ``postgresql+psycopg://postgres@127.0.0.1:PORT/DATABASE``.
    """
    with postgres_cluster(database) as cluster:
        yield cluster.url


@contextlib.contextmanager
def postgres_cluster(database: str = "squeal_test") -> Iterator[PostgresCluster]:
    """:func:`temporary_postgres`, yielding the cluster (its URL, stop and start)."""
    bindir = _require_bin()
    root = Path(tempfile.mkdtemp(prefix="squeal-pg-"))
    os.chmod(root, 0o755)
    data = root / "data"
    data.mkdir()
    if os.geteuid() == 0:
        shutil.chown(root, "postgres", "postgres")
        shutil.chown(data, "postgres", "postgres")
    port = free_port()
    started = False
    try:
        _run(
            [str(bindir / "initdb"), "-D", str(data), "-U", "postgres", "--auth=trust", "-E", "UTF8", "--no-sync"],
            "initdb",
        )
        options = f"-c listen_addresses=127.0.0.1 -c port={port} -k {root} -c fsync=off"
        _run(
            [str(bindir / "pg_ctl"), "-D", str(data), "-l", str(root / "server.log"), "-o", options, "-w", "start"],
            "pg_ctl start",
        )
        started = True
        _run([str(bindir / "createdb"), "-h", "127.0.0.1", "-p", str(port), "-U", "postgres", database], "createdb")
        url = f"postgresql+psycopg://postgres@127.0.0.1:{port}/{database}"
        yield PostgresCluster(url=url, bindir=bindir, data=data, log=root / "server.log", options=options)
    finally:
        if started:
            with contextlib.suppress(Exception):
                _run([str(bindir / "pg_ctl"), "-D", str(data), "-m", "immediate", "-w", "stop"], "pg_ctl stop")
        shutil.rmtree(root, ignore_errors=True)


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """Session fixture: the SQLAlchemy URL of a temporary PostgreSQL database."""
    with temporary_postgres() as url:
        yield url
