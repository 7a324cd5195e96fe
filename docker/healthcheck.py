#!/usr/bin/env python3
"""Container health check of the squeal image (standard library only, no curl needed).

Usage::

    squeal-healthcheck                      # the API: GET http://127.0.0.1:$SQUEAL_PORT/healthz
    squeal-healthcheck URL                  # any HTTP endpoint that answers 200 when healthy
    squeal-healthcheck --dask-worker URL    # a Dask worker: is it registered with the scheduler
                                            # whose HTTP server is URL (e.g. http://dask-scheduler:8787)?

Exit status 0 when healthy, 1 otherwise with a one-line reason on stderr, as
Docker's ``HEALTHCHECK`` expects.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
import urllib.error
import urllib.request
from collections.abc import Sequence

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


def worker_registered(scheduler_http: str) -> str | None:
    """Return ``None`` when a running worker of this host is registered, else the reason it is not.

    Parameters
    ----------
    scheduler_http
        Base URL of the scheduler's HTTP server (its ``/json/identity.json`` lists the workers).
    """
    identity = json.loads(_get(scheduler_http.rstrip("/") + "/json/identity.json"))
    workers: dict[str, dict[str, object]] = identity.get("workers", {})
    mine = local_addresses()
    for worker in workers.values():
        if str(worker.get("host")) in mine and worker.get("status", "running") == "running":
            return None
    return f"no running worker of this host ({', '.join(sorted(mine))}) among {len(workers)} registered"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the check; returns the exit status."""
    parser = argparse.ArgumentParser(prog="squeal-healthcheck", description="Health check of the squeal image.")
    parser.add_argument("url", nargs="?", help="URL answering 200 when healthy (default: the API's /healthz)")
    parser.add_argument("--dask-worker", metavar="SCHEDULER_HTTP", help="check this host's worker is registered")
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
    except (OSError, urllib.error.URLError, RuntimeError, ValueError) as exc:
        print(f"unhealthy: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
