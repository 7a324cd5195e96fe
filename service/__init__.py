"""squeal service: Monte-Carlo studies of the squeal model as asynchronous HTTP jobs.

Build the ASGI application with :func:`create_app` from a :class:`Settings`
object; nothing is created at import time.
"""

from __future__ import annotations

from .app import create_app
from .settings import Settings

__all__ = ["Settings", "create_app"]
