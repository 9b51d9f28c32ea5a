"""HTTP error bodies: domain errors → `{"detail": [{"loc", "msg", "type"}], ...}` responses.

Routes turn typed domain errors into `ApiError` with the builders here; `install` registers the
handlers that render them and that reshape FastAPI's own request-validation errors alike.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import orjson
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from model.graph.scene_graph import SceneGraphError
from planner import OptionsError, PlannerError, StartError, TaskParseError
from service.pipeline import GraphTooLargeError

Loc = Sequence[str | int]


def error_item(loc: Loc, msg: str, kind: str) -> dict[str, Any]:
    """One problem in the error body."""
    return {"loc": list(loc), "msg": msg, "type": kind}


class ApiError(HTTPException):
    """An HTTP error whose body is `{"detail": items, **extra}`."""

    def __init__(
        self,
        status_code: int,
        items: list[dict[str, Any]],
        extra: dict[str, Any] | None = None,
    ):
        super().__init__(status_code, detail="; ".join(str(i["msg"]) for i in items))
        self.items = items
        self.extra = dict(extra or {})

    def body(self) -> dict[str, Any]:
        return {"detail": self.items, **self.extra}


def invalid_graph(exc: SceneGraphError) -> ApiError:
    """422 listing every scene-graph problem under `body.graph`."""
    return ApiError(
        422,
        [
            error_item(("body", "graph", *p.loc), p.msg, p.kind or "graph_invalid")
            for p in exc.problems
        ],
    )


def graph_too_large(exc: GraphTooLargeError) -> ApiError:
    """413: the graph has more nodes than `CECI_MAX_NODES`."""
    return ApiError(413, [error_item(("body", "graph", "nodes"), str(exc), "graph_too_large")])


def task_not_understood(exc: TaskParseError) -> ApiError:
    """422 for a task the parser cannot map, with what it understood and what is supported."""
    msg = f"{exc.reason}; `supported` lists the categories, affordances and example phrases"
    return ApiError(
        422,
        [error_item(("body", "task"), msg, "task_not_understood")],
        {"understood": dict(exc.understood), "supported": exc.supported},
    )


def invalid_start(exc: StartError, field: str) -> ApiError:
    """422 at `body.start.<field>`: unknown or wrong-layer node, bad position, nothing reachable.

    An unknown start node is 422, not 404: it is a field of the body, not a missing resource.
    """
    return ApiError(422, [error_item(("body", "start", field), str(exc), "start_invalid")])


def invalid_options(exc: OptionsError) -> ApiError:
    """422 per problem, e.g. `body.options.visited.<id>` for a node not in the graph."""
    return ApiError(
        422, [error_item(("body", *p.loc), p.msg, "options_invalid") for p in exc.problems]
    )


def plan_failed(exc: PlannerError) -> ApiError:
    """422 for any other planner input error."""
    return ApiError(422, [error_item(("body",), str(exc), "plan_invalid")])


def not_ready() -> ApiError:
    """503 while the model is not loaded."""
    return ApiError(503, [error_item((), "the model is not loaded yet", "not_ready")])


def body_too_large(limit: int) -> bytes:
    """The 413 body that the body-limit middleware sends."""
    msg = f"request body is larger than {limit} bytes (CECI_MAX_BODY_BYTES)"
    return orjson.dumps({"detail": [error_item(("body",), msg, "body_too_large")]})


def bad_content_length(value: str) -> bytes:
    """The 400 body for a Content-Length header that is not a non-negative integer."""
    msg = f"Content-Length header {value!r} is not a non-negative integer"
    return orjson.dumps({"detail": [error_item(("header", "content-length"), msg, "bad_header")]})


def _dump(items: list[dict[str, Any]], **extra: Any) -> bytes:
    return orjson.dumps({"detail": items, **extra})


def unauthorized(reason: str) -> bytes:
    """The 401 body for a missing or wrong bearer token (CECI_API_TOKEN)."""
    return _dump([error_item(("header", "authorization"), reason, "unauthorized")])


def overloaded(msg: str) -> bytes:
    """The 503 body for a request shed by the concurrency limit."""
    return _dump([error_item((), msg, "overloaded")])


def timed_out(limit_s: float) -> bytes:
    """The 504 body for a request that ran past CECI_REQUEST_TIMEOUT_S."""
    msg = f"the request took longer than {limit_s:g} s (CECI_REQUEST_TIMEOUT_S) and was abandoned"
    return _dump([error_item((), msg, "timeout")])


def internal_error(request_id: str | None) -> bytes:
    """The 500 body for an unexpected server fault; the request id finds its logged traceback."""
    msg = (
        f"internal server error (request id {request_id}); the traceback is in the service log "
        "under this id"
    )
    return _dump([error_item((), msg, "internal_error")], request_id=request_id)


def invalid_body(items: list[dict[str, Any]]) -> ApiError:
    """422 for body values the JSON decoder or the input limits refuse (items name the field)."""
    return ApiError(422, items)


def _validation_item(err: dict[str, Any]) -> dict[str, Any]:
    """FastAPI's error minus the echoed `input` (which may be a whole graph)."""
    loc = list(err.get("loc", ()))
    kind = str(err.get("type", "invalid"))
    msg = str(err.get("msg", "invalid value"))
    if kind == "json_invalid":
        reason = (err.get("ctx") or {}).get("error", "invalid JSON")
        pos = loc[1] if len(loc) > 1 else "?"
        return error_item(("body",), f"malformed JSON: {reason} (at character {pos})", kind)
    return error_item(loc, msg, kind)


async def _handle_api_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, ApiError)
    return JSONResponse(exc.body(), status_code=exc.status_code)


def _is_json(request: Request) -> bool:
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    return media == "application/json" or media.endswith("+json")


async def _handle_validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    items = [_validation_item(dict(e)) for e in exc.errors()]
    if not _is_json(request) and any(i["loc"] == ["body"] for i in items):
        media = request.headers.get("content-type") or "none"
        items = [
            error_item(
                ("header", "content-type"),
                f"the body must be JSON sent with Content-Type: application/json (got {media})",
                "content_type",
            )
        ]
    return JSONResponse({"detail": items}, status_code=422)


async def _handle_http_error(request: Request, exc: Exception) -> JSONResponse:
    """404, 405 and other framework errors, in the same body shape."""
    assert isinstance(exc, HTTPException)
    if exc.status_code == 400 and isinstance(exc.__cause__, UnicodeDecodeError):
        # FastAPI's "There was an error parsing the body": the bytes are not UTF-8 text.
        msg = f"malformed JSON: the body is not UTF-8 text (byte {exc.__cause__.start})"
        return JSONResponse(
            {"detail": [error_item(("body",), msg, "json_invalid")]}, status_code=422
        )
    return JSONResponse(
        {"detail": [error_item((), str(exc.detail), "http_error")]},
        status_code=exc.status_code,
        headers=exc.headers,
    )


def install(app: FastAPI) -> None:
    """Register the error handlers on `app`."""
    app.add_exception_handler(ApiError, _handle_api_error)
    app.add_exception_handler(HTTPException, _handle_http_error)
    app.add_exception_handler(RequestValidationError, _handle_validation_error)
