"""Strict JSON request bodies (orjson, nested at most MAX_JSON_DEPTH levels; refusals are 422s),
and `GraphRequest` bodies validated from their bytes before FastAPI's handler: a msgspec fast
path, else the full path (orjson, the pydantic model, `SceneGraph.from_dict`) naming every problem.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
from collections.abc import Callable, Coroutine, Iterator
from typing import Any

import msgspec
import orjson
from fastapi import Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute
from pydantic import ValidationError

from model.graph.errors import SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop import formats
from service.api import errors
from service.api.compute import in_worker, mark_body_size
from service.api.deps import check_content_length, is_json
from service.api.schemas.requests import GraphRequest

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
            text, parse_constant=_NonFinite, parse_float=_parse_float, parse_int=_parse_int
        )
    except (ValueError, RecursionError):
        return None
    found = _non_finite(data)
    first = list(itertools.islice(found, errors.MAX_ERROR_ITEMS))
    if not first:
        return None
    return errors.invalid_body(
        [
            errors.error_item(
                ("body", *path),
                f"{text[:40]} is not a finite number; JSON numbers must be finite "
                f"(at most {_FLOAT_MAX:.4g} in magnitude)",
                "number_not_finite",
            )
            for path, text in first
        ],
        omitted=sum(1 for _ in found),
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


def _json_invalid(exc: json.JSONDecodeError) -> RequestValidationError:
    """FastAPI's own error for malformed JSON."""
    return RequestValidationError(
        [
            {
                "type": "json_invalid",
                "loc": ("body", exc.pos),
                "msg": "JSON decode error",
                "input": {},
                "ctx": {"error": exc.msg},
            }
        ]
    )


@functools.lru_cache(maxsize=16)
def _envelope(model: type[GraphRequest], limits: GraphLimits) -> msgspec.json.Decoder[Any]:
    """A decoder of `model`'s body: the graph typed, other fields raw, unknown fields refused."""
    fields: list[Any] = [("graph", formats.marked_document_type(limits))]
    fields += [(name, msgspec.Raw, msgspec.Raw()) for name in model.model_fields if name != "graph"]
    struct = msgspec.defstruct(f"{model.__name__}Body", fields, forbid_unknown_fields=True)
    return msgspec.json.Decoder(struct)


def _fast(raw: bytes, model: type[GraphRequest], limits: GraphLimits) -> GraphRequest | None:
    """The body when it is valid and our graph shape, else None (the full path decides)."""
    try:
        body = _envelope(model, limits).decode(raw)
        graph = None if formats.is_marked(body.graph) else SceneGraph.from_document(body.graph)
        if graph is None:
            return None
        values: dict[str, Any] = {"graph": graph}
        for name in model.model_fields:
            value = getattr(body, name) if name != "graph" else b""
            if len(value):  # present
                values[name] = orjson.loads(memoryview(value))
        return model.model_validate(values, context={"limits": limits})
    except (
        msgspec.MsgspecError,
        RecursionError,
        orjson.JSONDecodeError,
        SceneGraphError,
        ValidationError,
    ):
        return None


def _full(raw: bytes, model: type[GraphRequest], limits: GraphLimits) -> GraphRequest:
    """The body, or the error that names every problem."""
    try:
        data = decode_json(raw)
    except json.JSONDecodeError as exc:
        raise _json_invalid(exc) from exc
    try:
        body = model.model_validate(data, context={"limits": limits})
    except ValidationError as exc:
        found = exc.errors(include_url=False, include_input=False)
        raise errors.validation_error([{**e, "loc": ("body", *e["loc"])} for e in found]) from exc
    if isinstance(body.graph, dict) and formats.detect(body.graph) is formats.DEFAULT:
        body.graph = SceneGraph.from_dict(body.graph, limits)  # errors: the registered handlers
    return body


def parse_graph_body(raw: bytes, model: type[GraphRequest], limits: GraphLimits) -> GraphRequest:
    """Validate a graph request body; raises the 422 and 413 errors."""
    return _fast(raw, model, limits) or _full(raw, model, limits)


class StrictJsonRequest(Request):
    """A request whose `json()` is `decode_json` of its body."""

    async def json(self) -> Any:
        if not hasattr(self, "_json"):
            self._json = decode_json(await self.body())
        return self._json


class StrictJsonRoute(APIRoute):
    """An APIRoute whose endpoint gets a StrictJsonRequest (a `GraphRequest` body validated)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        model = self.body_field.field_info.annotation if self.body_field is not None else None
        graph_model = model if isinstance(model, type) and issubclass(model, GraphRequest) else None

        async def strict_handler(request: Request) -> Response:
            strict = StrictJsonRequest(request.scope, request.receive)
            check_content_length(strict)  # before any byte of the body is read
            if graph_model is not None and is_json(strict):
                raw = await strict.body()
                if raw:
                    settings = request.app.state.settings
                    limits = GraphLimits.from_settings(settings)
                    if mark_body_size(strict, len(raw), settings.inline_max_bytes):
                        strict._json = parse_graph_body(raw, graph_model, limits)
                    else:
                        strict._json = await in_worker(
                            strict, parse_graph_body, raw, graph_model, limits
                        )
            return await handler(strict)

        return strict_handler
