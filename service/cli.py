"""The ``squeal-service`` command line: serve, manage keys, migrate, quick start.

Errors are one line ``squeal-service: error: ...`` on stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence
from types import FrameType
from typing import Any, NoReturn

from pydantic import ValidationError

from .settings import Settings

__all__ = ["main"]


class _UsageError(Exception):
    """A command-line input or the configuration is unusable."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise _UsageError(message)


def _add_db(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--database-url", help="SQLAlchemy URL (env SQUEAL_DATABASE_URL; default sqlite:///squeal-service.db)"
    )


def _add_serve(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", help="listen address (env SQUEAL_HOST; default 127.0.0.1)")
    p.add_argument("--port", type=int, help="listen port (env SQUEAL_PORT; default 8000)")
    p.add_argument("--workers", type=int, help="processes of the process pool (env SQUEAL_WORKERS; default: CPUs)")
    p.add_argument("--dask-scheduler", help="Dask scheduler address, e.g. tcp://host:8786 (env SQUEAL_DASK_SCHEDULER)")
    p.add_argument("--log-level", help="log level (env SQUEAL_LOG_LEVEL; default info)")
    p.add_argument(
        "--log-format", choices=["text", "json"], help="log line format (env SQUEAL_LOG_FORMAT; default text)"
    )
    _add_db(p)


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="squeal-service", description="HTTP service running Monte-Carlo studies of squeal.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_serve(sub.add_parser("serve", help="apply migrations, resume unfinished studies and serve HTTP"))
    p = sub.add_parser("quickstart", help="migrate, create and print a local API key, and serve")
    _add_serve(p)
    p.add_argument("--name", default="local", help="name of the new key (default local)")
    _add_db(sub.add_parser("migrate", help="apply the database migrations and exit"))
    keys = sub.add_parser("keys", help="API keys")
    ksub = keys.add_subparsers(dest="keys_command", required=True, parser_class=_Parser)
    p = ksub.add_parser("create", help="create a key; prints it alone on the last line")
    p.add_argument("--name", required=True, help="who or what the key is for")
    _add_db(p)
    _add_db(ksub.add_parser("list", help="list the keys: id, name, prefix, created, status (never the keys)"))
    p = ksub.add_parser("revoke", help="revoke a key by its id (from `keys create` or `keys list`)")
    p.add_argument("id", help="the key's id")
    _add_db(p)
    studies = sub.add_parser("studies", help="studies and uncertainty jobs (admin)")
    ssub = studies.add_subparsers(dest="studies_command", required=True, parser_class=_Parser)
    p = ssub.add_parser(
        "cancel", help="cancel every queued or running study and uncertainty job of a key (e.g. after revoking it)"
    )
    p.add_argument("--key", required=True, dest="key_id", help="the key's id (from `keys list`)")
    _add_db(p)
    p = sub.add_parser(
        "prune", help="delete finished studies (with their results and samples) and uncertainty jobs older than DAYS"
    )
    p.add_argument("--older-than", required=True, dest="days", help="days since the study finished (> 0)")
    p.add_argument(
        "--status",
        default="succeeded,failed,cancelled",
        help="comma-separated statuses to prune (default succeeded,failed,cancelled)",
    )
    _add_db(p)
    return parser


def _key_id(text: str) -> int:
    if not text.isdigit() or not 1 <= int(text) <= 2**31 - 1:
        raise _UsageError(f"invalid key id {text!r}; pass the id shown by `keys list`")
    return int(text)


def _cmd_studies(args: argparse.Namespace) -> None:
    from .db import make_sessionmaker
    from .jobs.store import cancel_key_studies
    from .jobs.uq import cancel_key_jobs

    key_id = _key_id(args.key_id)
    settings = _settings(args)
    engine = _engine(settings)
    try:
        sessions = make_sessionmaker(engine)
        ids = cancel_key_studies(sessions, key_id)
        uq_ids = cancel_key_jobs(sessions, key_id)
    finally:
        engine.dispose()
    print(
        f"cancelled {len(ids)} studies and {len(uq_ids)} uncertainty jobs of key {key_id}"
        + "".join(f"\n{i}" for i in ids)
        + "".join(f"\nuq {i}" for i in uq_ids)
    )


def _cmd_prune(args: argparse.Namespace) -> None:
    import math
    from datetime import timedelta

    from .db import make_sessionmaker
    from .jobs.store import TERMINAL, prune_studies
    from .jobs.uq import prune_jobs
    from .models import utcnow

    try:
        days = float(args.days)
    except ValueError:
        raise _UsageError(f"--older-than {args.days!r}: not a number of days") from None
    if not math.isfinite(days) or not 0 < days <= 36500:
        raise _UsageError(f"--older-than {args.days!r}: days must be > 0 and at most 36500")
    statuses = [x.strip() for x in args.status.split(",") if x.strip()]
    bad = [x for x in statuses if x not in TERMINAL]
    if not statuses or bad:
        raise _UsageError(
            f"--status {args.status!r}: choose from {', '.join(TERMINAL)} (queued and running studies are kept)"
        )
    settings = _settings(args)
    engine = _engine(settings)
    before = utcnow() - timedelta(days=days)
    try:
        sessions = make_sessionmaker(engine)
        n = prune_studies(sessions, before, statuses)
        n_uq = prune_jobs(sessions, before, statuses)
    finally:
        engine.dispose()
    print(
        f"deleted {n} studies and {n_uq} uncertainty jobs ({', '.join(statuses)}) finished more than {days:g} days ago"
    )


def _settings(args: argparse.Namespace) -> Settings:
    overrides: dict[str, Any] = {}
    for name in ("database_url", "host", "port", "workers", "dask_scheduler", "log_level", "log_format"):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = value
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        first = exc.errors()[0]
        field = str(first["loc"][0]) if first["loc"] else "settings"
        raise _UsageError(f"{field} (--{field.replace('_', '-')} or SQUEAL_{field.upper()}): {first['msg']}") from None


def _engine(settings: Settings) -> Any:
    from .db import make_engine, migrate

    try:
        engine = make_engine(settings.database_url)
    except ValueError as exc:
        raise _UsageError(str(exc)) from None
    try:
        migrate(engine)
    except Exception as exc:
        detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise _UsageError(f"cannot prepare the database {engine.url.render_as_string()!r}: {detail}") from None
    return engine


def _create_key(settings: Settings, name: str) -> str:
    from .db import make_sessionmaker
    from .jobs.store import create_key

    if not name.strip() or len(name) > 200:
        raise _UsageError("--name must be 1 to 200 characters")
    engine = _engine(settings)
    try:
        row, key = create_key(make_sessionmaker(engine), name)
    finally:
        engine.dispose()
    print(f"created API key {name!r} (id {row.id}); send it as `Authorization: Bearer <key>`; it is shown only once:")
    print(key, flush=True)
    return key


def http_stack() -> tuple[str, str]:
    """The HTTP implementation and event loop of uvicorn: ``httptools`` and ``uvloop`` when installed.

    Both are dependencies of the service; without them uvicorn falls back to ``h11`` (a pure-Python
    parser, which under load took much of each status poll's time) and asyncio's own loop.
    """
    import importlib.util

    http = "httptools" if importlib.util.find_spec("httptools") is not None else "h11"
    loop = "uvloop" if importlib.util.find_spec("uvloop") is not None else "asyncio"
    return http, loop


def _serve(settings: Settings) -> None:
    import logging.config

    import uvicorn

    from .app import create_app
    from .logs import logging_config

    logging.config.dictConfig(logging_config(settings.log_level, settings.log_format))

    _engine(settings).dispose()
    # Database calls run in worker threads; a short GIL switch interval keeps their hand-over to and
    # from the busy event loop quick under many concurrent requests.
    sys.setswitchinterval(0.0005)
    app = create_app(settings, freeze_gc=True)
    stopping: threading.Event = app.state.stopping

    class _Server(uvicorn.Server):
        def handle_exit(self, sig: int, frame: FrameType | None) -> None:
            # Tell the event streams first: they end with a `stopping` event, so that uvicorn's
            # graceful shutdown does not wait for their clients to disconnect.
            stopping.set()
            super().handle_exit(sig, frame)

    # SIGTERM: requests still running after most of SQUEAL_SHUTDOWN_TIMEOUT_S are cut, then the
    # lifespan kills the workers (their work is abandoned; unstored chunks are recomputed at the next
    # start), so that the whole exit stays within the timeout.
    graceful = max(0.5, settings.shutdown_timeout_s - 3.0)
    http, loop = http_stack()
    config = uvicorn.Config(
        app,
        host=settings.host,
        port=settings.port,
        log_level=settings.log_level,
        log_config=logging_config(settings.log_level, settings.log_format),
        timeout_graceful_shutdown=graceful,  # type: ignore[arg-type]  # a float works; the hint says int
        http=http,
        loop=loop,
    )
    _Server(config).run()


def _cmd_keys(args: argparse.Namespace) -> None:
    settings = _settings(args)
    if args.keys_command == "create":
        _create_key(settings, args.name)
        return
    from .db import as_utc, make_sessionmaker
    from .jobs.store import list_keys, revoke_key

    key_id = None
    if args.keys_command == "revoke":
        if not args.id.isdigit() or not 1 <= int(args.id) <= 2**31 - 1:
            raise _UsageError(f"invalid key id {args.id!r}; pass the id shown by `keys list`")
        key_id = int(args.id)
    engine = _engine(settings)
    try:
        sessions = make_sessionmaker(engine)
        if key_id is not None:
            row = revoke_key(sessions, key_id)
            if row is None:
                raise _UsageError(f"no API key with id {key_id} (see `keys list`)")
            print(f"revoked API key {row.id} ({row.name!r}); a running server refuses it within 2 s")
            return
        for row in list_keys(sessions):
            revoked = as_utc(row.revoked_at)
            status = "active" if revoked is None else f"revoked {revoked.isoformat()}"
            print(f"{row.id}\t{row.name}\t{row.prefix}...\t{row.created_at.isoformat()}\t{status}")
    finally:
        engine.dispose()


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``squeal-service`` command line; return the exit status."""
    try:
        args = _build_parser().parse_args(argv)
        if args.command == "keys":
            _cmd_keys(args)
        elif args.command == "studies":
            _cmd_studies(args)
        elif args.command == "prune":
            _cmd_prune(args)
        elif args.command == "migrate":
            settings = _settings(args)
            _engine(settings).dispose()
            print(f"database {settings.database_url!r} is at the newest schema")
        elif args.command == "quickstart":
            settings = _settings(args)
            _create_key(settings, args.name)
            print(f"serving on http://{settings.host}:{settings.port} (docs at /docs); Ctrl-C stops", flush=True)
            _serve(settings)
        else:
            _serve(_settings(args))
    except _UsageError as exc:
        print(f"squeal-service: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
