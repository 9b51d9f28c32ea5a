"""Strict JSON request bodies: a route class whose requests decode JSON with orjson.

Python's `json` accepts `NaN`, `Infinity` and numbers that overflow to infinity, and raises
RecursionError (a 500) on deeply nested input. Here the body is decoded with orjson, which
accepts only RFC 8259 JSON, nested at most 1024 levels. When it refuses a body, the refusal is
explained: a non-finite number becomes a 422 naming the field that holds it
(`["body", "graph", "nodes", 3, "position", 0]`), too deep a nesting or bytes that are not UTF-8
a 422 saying so; any other
error stays FastAPI's `json_invalid` (rendered by `service.api.errors` with its character offset).
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Coroutine, Iterator
from typing import Any

import orjson
from fastapi import Request, Response
from fastapi.routing import APIRoute

from service.api import errors

MAX_JSON_DEPTH = 1024  # orjson's nesting limit
_FLOAT_MAX = 1.7976931348623157e308
Path = tuple[str | int, ...]


class _NonFinite:
    """Stands in for a number JSON cannot carry, remembering how it was written."""

    __slots__ = ("text",)

    def __init__(self, text: str):
        self.text = text


def _parse_float(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def _parse_int(text: str) -> int | _NonFinite:
    value = int(text)
    return value if abs(value) <= _FLOAT_MAX else _NonFinite(text)


def _non_finite(data: Any) -> Iterator[tuple[Path, str]]:
    """(path, text) of every `_NonFinite` in a decoded document (iterative: no recursion)."""
    stack: list[tuple[Path, Any]] = [((), data)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, _NonFinite):
            yield path, value.text
        elif isinstance(value, dict):
            stack.extend(((*path, k), v) for k, v in reversed(value.items()))
        elif isinstance(value, list):
            stack.extend(((*path, i), v) for i, v in reversed(list(enumerate(value))))


def _explain(body: bytes, exc: orjson.JSONDecodeError) -> errors.ApiError | None:
    """A 422 naming what orjson refused, when it is a non-finite number or a too-deep nesting."""
    if "depth limit" in exc.msg:
        msg = f"malformed JSON: nested deeper than {MAX_JSON_DEPTH} levels (at character {exc.pos})"
        return errors.invalid_body([errors.error_item(("body",), msg, "json_too_deep")])
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as bad:
        msg = f"malformed JSON: the body is not UTF-8 text (byte {bad.start})"
        return errors.invalid_body([errors.error_item(("body",), msg, "json_invalid")])
    try:
        data = json.loads(
            text,
            parse_constant=_NonFinite,
            parse_float=_parse_float,
            parse_int=_parse_int,
        )
    except (ValueError, RecursionError):
        return None
    found = list(_non_finite(data))
    if not found:
        return None
    return errors.invalid_body(
        [
            errors.error_item(
                ("body", *path),
                f"{text} is not a finite number; JSON numbers must be finite "
                f"(at most {_FLOAT_MAX:.4g} in magnitude)",
                "number_not_finite",
            )
            for path, text in found
        ]
    )


def decode_json(body: bytes) -> Any:
    """Decode a request body strictly. Raises ApiError (422) or json.JSONDecodeError."""
    try:
        return orjson.loads(body)
    except orjson.JSONDecodeError as exc:
        explained = _explain(body, exc)
        if explained is not None:
            raise explained from exc
        raise


class StrictJsonRequest(Request):
    """A request whose `json()` is `decode_json` of its body."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = decode_json(await self.body())
        return self._json


class StrictJsonRoute(APIRoute):
    """An APIRoute that hands its endpoint a StrictJsonRequest."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()

        async def strict_handler(request: Request) -> Response:
            return await handler(StrictJsonRequest(request.scope, request.receive))

        return strict_handler
