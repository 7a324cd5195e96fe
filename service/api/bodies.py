"""Request bodies checked before FastAPI reads them: their media type, and JSON bounded in size and shape.

Validation had no bound but the body's size: a 5.9 MB body of 500 000 unknown keys froze the
server for 15 s (one validation error per key) and answered a 45 MB error; a list of 2 million
numbers stalled it for about a second before its length was checked. :func:`check_json` rejects
such a body in a few milliseconds, before the schema sees it:

- at most :data:`MAX_JSON_ITEMS` values (array items and object members; counted on the bytes
  first, before the body is parsed), at most :data:`MAX_OBJECT_KEYS` keys in one object and
  at most :data:`MAX_JSON_DEPTH` levels of nesting;
- no key twice in one object (JSON parsers disagree on which copy wins);

and the validation-error answer lists at most :data:`MAX_ERRORS` errors.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import Request

from ..errors import ApiError, RequestInvalidError

__all__ = [
    "MAX_ERRORS",
    "MAX_JSON_DEPTH",
    "MAX_JSON_ITEMS",
    "MAX_OBJECT_KEYS",
    "check_json",
    "form_body",
    "is_json",
    "media_type",
]

MAX_JSON_ITEMS = 100_000
"""Values of one body: more than three grids' lists of 10 000 numbers and every parameter."""
MAX_OBJECT_KEYS = 256
"""Keys of one JSON object (a request's largest, ``params``, takes at most 64)."""
MAX_JSON_DEPTH = 32
"""Nesting of arrays and objects (a request nests 3 deep)."""
MAX_ERRORS = 20
"""Validation errors listed in one ``422`` answer (the first ones; the answer says how many more)."""


class _RejectedError(Exception):
    def __init__(self, msg: str) -> None:
        super().__init__(msg)
        self.msg = msg


def _pairs(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    if len(pairs) > MAX_OBJECT_KEYS:
        raise _RejectedError(f"a JSON object of the body has {len(pairs)} keys; at most {MAX_OBJECT_KEYS} are accepted")
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _RejectedError(f"the key {key[:64]!r} appears twice in one JSON object; give each key once")
        out[key] = value
    return out


def _depth(value: Any) -> int:
    deepest, stack = 0, [(value, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, dict | list):
            if depth > MAX_JSON_DEPTH:
                return depth
            deepest = max(deepest, depth)
            stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, dict) else node))
    return deepest


def check_json(body: bytes | str, loc: tuple[str, ...] = ("body",)) -> None:
    """Raise :class:`..errors.RequestInvalidError` (``422`` at ``loc``) unless ``body`` is within the bounds above.

    A body that is not JSON at all passes: FastAPI's own parser reports where it breaks.
    """
    raw = body.encode() if isinstance(body, str) else body
    separators = raw.count(b",") + raw.count(b":")
    if separators > MAX_JSON_ITEMS:
        raise RequestInvalidError(
            loc, f"the body has about {separators} JSON values; at most {MAX_JSON_ITEMS} are accepted"
        )
    try:
        value = json.loads(raw, object_pairs_hook=_pairs)
    except _RejectedError as exc:
        raise RequestInvalidError(loc, exc.msg) from None
    except RecursionError:
        raise RequestInvalidError(loc, f"the body nests deeper than {MAX_JSON_DEPTH} levels") from None
    except json.JSONDecodeError:
        return
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise RequestInvalidError(loc, f"the body holds a value JSON numbers cannot carry here ({exc})") from None
    if _depth(value) > MAX_JSON_DEPTH:
        raise RequestInvalidError(loc, f"the body nests deeper than {MAX_JSON_DEPTH} levels")


def media_type(content_type: str | None) -> str:
    """The lower-case media type of a ``Content-Type`` header, without its parameters (``""`` when absent)."""
    return (content_type or "").split(";", 1)[0].strip().lower()


def is_json(content_type: str | None) -> bool:
    """Whether a ``Content-Type`` names JSON (``application/json`` or a ``+json`` type)."""
    kind = media_type(content_type)
    return kind == "application/json" or (kind.startswith("application/") and kind.endswith("+json"))


async def form_body(request: Request) -> None:
    """Dependency of a form route: ``415`` unless the body is a form (a JSON body would read as no fields)."""
    given = media_type(request.headers.get("content-type"))
    if given not in ("multipart/form-data", "application/x-www-form-urlencoded"):
        raise ApiError(
            415, f"the body must be a form (Content-Type: multipart/form-data), got {given or 'no media type'!r}"
        )
