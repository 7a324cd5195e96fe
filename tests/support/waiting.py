"""Waiting on states, not on the clock: poll a condition until it holds.

``guard_s`` is only a guard against a hang (a test that would otherwise never end); it is far
longer than any state change takes on a busy machine and is not what a test claims.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Awaitable, Callable
from typing import TypeVar

__all__ = ["GUARD_S", "until", "until_async"]

T = TypeVar("T")

GUARD_S = 900.0


def until(check: Callable[[], T], what: str, *, guard_s: float = GUARD_S, poll_s: float = 0.02) -> T:
    """Return ``check()`` as soon as it is truthy; fail (naming ``what``) only after ``guard_s``."""
    start = time.monotonic()
    while not (value := check()):
        if time.monotonic() - start > guard_s:
            raise AssertionError(f"still waiting after {guard_s:.0f} s for {what}")
        time.sleep(poll_s)
    return value


async def until_async(
    check: Callable[[], Awaitable[T]], what: str, *, guard_s: float = GUARD_S, poll_s: float = 0.02
) -> T:
    """:func:`until` for an asynchronous condition."""
    start = time.monotonic()
    while not (value := await check()):
        if time.monotonic() - start > guard_s:
            raise AssertionError(f"still waiting after {guard_s:.0f} s for {what}")
        await asyncio.sleep(poll_s)
    return value
