#!/usr/bin/env python3
"""Container health check of the squeal image (no curl needed: urllib for HTTP, Dask's RPC for workers).

Usage::

    squeal-healthcheck                      # the API: GET http://127.0.0.1:$SQUEAL_PORT/healthz
    squeal-healthcheck URL                  # any HTTP endpoint that answers 200 when healthy
    squeal-healthcheck --dask-worker ADDR   # a Dask worker: is it registered with the scheduler
                                            # at ADDR (e.g. tcp://dask-scheduler:8786)?

Exit status 0 when healthy, 1 otherwise with a one-line reason on stderr, as
Docker's ``HEALTHCHECK`` expects.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys
import urllib.error
import urllib.request
from collections.abc import Sequence
from typing import Any

TIMEOUT_S = 4.0


def _get(url: str) -> bytes:
    with urllib.request.urlopen(url, timeout=TIMEOUT_S) as response:
        if response.status != 200:
            raise RuntimeError(f"{url} answered HTTP {response.status}")
        body: bytes = response.read()
        return body


def local_addresses() -> set[str]:
    """IP addresses of this host (container): those of its hostname, plus loopback."""
    found = {"127.0.0.1", "::1"}
    try:
        for info in socket.getaddrinfo(socket.gethostname(), None):
            found.add(str(info[4][0]))
    except OSError:
        pass
    return found


def worker_registered(scheduler: str) -> str | None:
    """Return ``None`` when a running worker of this host is registered, else the reason it is not.

    Parameters
    ----------
    scheduler
        Address of the Dask scheduler (``tcp://dask-scheduler:8786``); asked over Dask's own protocol
        (its HTTP ``/json/identity.json`` fails intermittently once tasks have run).
    """
    import asyncio

    from distributed.core import rpc

    async def identity() -> dict[str, Any]:
        scheduler_rpc = rpc(scheduler, timeout=TIMEOUT_S)
        try:
            answer: dict[str, Any] = await asyncio.wait_for(scheduler_rpc.identity(), TIMEOUT_S)
            return answer
        finally:
            await scheduler_rpc.close_rpc()

    workers: dict[str, dict[str, Any]] = asyncio.run(identity()).get("workers", {})
    mine = local_addresses()
    for worker in workers.values():
        running = str(worker.get("status", "running")).rsplit(".", 1)[-1] == "running"
        if str(worker.get("host")) in mine and running:
            return None
    return f"no running worker of this host ({', '.join(sorted(mine))}) among {len(workers)} registered"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; returns the exit status."""
    parser = argparse.ArgumentParser(prog="squeal-healthcheck", description="Health check of the squeal image.")
    parser.add_argument("url", nargs="?", help="URL answering 200 when healthy (default: the API's /healthz)")
    parser.add_argument("--dask-worker", metavar="SCHEDULER", help="check this host's worker is registered there")
    args = parser.parse_args(argv)
    try:
        if args.dask_worker:
            reason = worker_registered(args.dask_worker)
            if reason is not None:
                print(f"unhealthy: {reason}", file=sys.stderr)
                return 1
            return 0
        url = args.url or f"http://127.0.0.1:{os.environ.get('SQUEAL_PORT', '8000')}/healthz"
        _get(url)
    except (OSError, urllib.error.URLError, RuntimeError, ValueError, TimeoutError) as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
