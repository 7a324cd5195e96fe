"""The server's log lines: time, level, logger and message on every line; JSON on request.

``SQUEAL_LOG_FORMAT=text`` (default) writes ``2026-12-18T12:00:00.123+0000 INFO squeal.service.jobs: ...``;
``json`` writes one object a line with ``time``, ``level``, ``logger``, ``message`` (and ``exception``
when there is one). uvicorn's own loggers (start-up, errors, access lines) use the same format.
"""

from __future__ import annotations

import json
import logging
from typing import Any, Literal

__all__ = ["JsonFormatter", "logging_config"]

_TEXT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
_TIME = "%Y-%m-%dT%H:%M:%S"


class JsonFormatter(logging.Formatter):
    """One JSON object a line: ``time`` (ISO 8601, UTC offset), ``level``, ``logger``, ``message``."""

    def format(self, record: logging.LogRecord) -> str:
        """The record as one line of JSON."""
        out: dict[str, Any] = {
            "time": self.formatTime(record, _TIME) + f".{int(record.msecs):03d}" + _offset(record),
            "level": record.levelname,
            "logger": record.name,
            "message": record.getMessage(),
        }
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return json.dumps(out, ensure_ascii=False)


def _offset(record: logging.LogRecord) -> str:
    import time

    return time.strftime("%z", time.localtime(record.created))


class TextFormatter(logging.Formatter):
    """``TIME LEVEL LOGGER: MESSAGE`` with milliseconds and the UTC offset."""

    def formatTime(self, record: logging.LogRecord, datefmt: str | None = None) -> str:  # noqa: N802
        """ISO 8601 with milliseconds and the UTC offset (``datefmt`` is not used)."""
        return super().formatTime(record, _TIME) + f".{int(record.msecs):03d}" + _offset(record)


def logging_config(level: str, fmt: Literal["text", "json"]) -> dict[str, Any]:
    """A :func:`logging.config.dictConfig` for the server (also uvicorn's ``log_config``)."""
    numeric = "DEBUG" if level.lower() == "trace" else level.upper()
    formatter: dict[str, Any] = (
        {"()": "service.logs.JsonFormatter"} if fmt == "json" else {"()": "service.logs.TextFormatter", "fmt": _TEXT}
    )
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "formatters": {"squeal": formatter},
        "handlers": {"stderr": {"class": "logging.StreamHandler", "formatter": "squeal", "stream": "ext://sys.stderr"}},
        "loggers": {
            "uvicorn": {"handlers": ["stderr"], "level": numeric, "propagate": False},
            "uvicorn.error": {"level": numeric},
            "uvicorn.access": {"handlers": ["stderr"], "level": numeric, "propagate": False},
            "squeal": {"handlers": ["stderr"], "level": numeric, "propagate": False},
        },
        "root": {"handlers": ["stderr"], "level": "WARNING"},
    }
