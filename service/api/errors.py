"""HTTP errors: one body shape, `{"detail": [{"loc", "msg", "type"}], **extra}`, bounded.

A body lists at most MAX_ERROR_ITEMS clipped items within max(request size, MIN_ERROR_BYTES);
a last `more_problems` item counts the rest.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import orjson
from fastapi import Request, Response
from starlette.exceptions import HTTPException

from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.interop.extras import MissingExtraError
from model.nn.observations import ObservationError
from model.taxonomy.label_space import LabelSpaceError
from planner import OptionsError, PlannerError, StartError, TaskParseError
from planner.limits import PlanTooLargeError, WorkCancelled

Loc = Sequence[str | int]
MAX_ERROR_ITEMS = 100  # items listed in one error body; the rest are counted
MIN_ERROR_BYTES = 16 * 1024  # the items may take this many bytes, or the request's size if larger
MAX_MSG_CHARS = 1000
MAX_LOC_CHARS = 200
BODY_BYTES_KEY = "ceci.body_bytes"  # scope key: the request body's size, once received


def error_item(loc: Loc, msg: str, kind: str) -> dict[str, Any]:
    """One problem in the error body."""
    return {"loc": list(loc), "msg": msg, "type": kind}


def _clip(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit] + f"... ({len(text) - limit} more chars)"


def _clipped(item: Mapping[str, Any]) -> dict[str, Any]:
    loc = [p if not isinstance(p, str) else _clip(p, MAX_LOC_CHARS) for p in item["loc"]]
    return {**item, "loc": loc[:16], "msg": _clip(str(item["msg"]), MAX_MSG_CHARS)}


def bounded_items(
    items: Sequence[Mapping[str, Any]], omitted: int = 0, budget_bytes: int = MIN_ERROR_BYTES
) -> list[dict[str, Any]]:
    """The clipped items that fit `budget_bytes`, then a `more_problems` item for the rest."""
    out: list[dict[str, Any]] = []
    size = 0
    for item in items:
        clipped = _clipped(item)
        n = len(orjson.dumps(clipped)) + 1
        if len(out) >= MAX_ERROR_ITEMS or (out and size + n > budget_bytes):
            break
        out.append(clipped)
        size += n
    rest = len(items) - len(out) + omitted
    if rest > 0:
        out.append(
            error_item(
                (),
                f"{rest} more problem(s) not listed: an error lists at most {MAX_ERROR_ITEMS}, "
                "within the size of the request; fix these and send it again",
                "more_problems",
            )
        )
    return out


def error_body(
    items: Sequence[Mapping[str, Any]],
    extra: Mapping[str, Any] | None = None,
    omitted: int = 0,
    budget_bytes: int = MIN_ERROR_BYTES,
) -> bytes:
    """The JSON bytes of every error response: `{"detail": items, **extra}`, bounded."""
    detail = bounded_items(items, omitted, budget_bytes)
    return orjson.dumps({"detail": detail, **(extra or {})})


class ApiError(HTTPException):
    """An HTTP error with body `{"detail": items, **extra}`; `omitted` counts unlisted ones."""

    def __init__(
        self,
        status_code: int,
        items: list[dict[str, Any]],
        extra: Mapping[str, Any] | None = None,
        headers: Mapping[str, str] | None = None,
        omitted: int = 0,
    ):
        super().__init__(
            status_code, detail="; ".join(str(i["msg"]) for i in items[:20]), headers=headers
        )
        self.items = items
        self.extra = dict(extra or {})
        self.omitted = omitted

    def body(self, budget_bytes: int = MIN_ERROR_BYTES) -> bytes:
        return error_body(self.items, self.extra, self.omitted, budget_bytes)


def error_budget(request: Request | None) -> int:
    """Bytes an error's items may take: the request body's size, at least MIN_ERROR_BYTES."""
    if request is None:
        return MIN_ERROR_BYTES
    size = request.scope.get(BODY_BYTES_KEY)
    if not isinstance(size, int):
        declared = request.headers.get("content-length", "")
        size = int(declared) if declared.isdigit() else 0
    return max(MIN_ERROR_BYTES, size)


def error_response(exc: ApiError, close: bool = False, request: Request | None = None) -> Response:
    """`exc` as a response (`close`: with `Connection: close`), bounded by `request`'s size."""
    headers = dict(exc.headers or {})
    if close:
        headers["Connection"] = "close"
    return Response(
        exc.body(error_budget(request)),
        status_code=exc.status_code,
        headers=headers,
        media_type="application/json",
    )


# ------------------------------------------------------------------------- the errors
_CLOSE = {"Connection": "close"}


def _one(
    status: int,
    loc: Loc,
    msg: str,
    kind: str,
    extra: Mapping[str, Any] | None = None,
    headers: Mapping[str, str] | None = None,
) -> ApiError:
    """An ApiError of one problem."""
    return ApiError(status, [error_item(loc, msg, kind)], extra, headers)


def invalid_graph(exc: SceneGraphError) -> ApiError:
    """422 listing the scene-graph problems under `body.graph` (and counting the rest)."""
    items = [
        error_item(("body", "graph", *p.loc), p.msg, p.kind or "graph_invalid")
        for p in exc.problems
    ]
    return ApiError(422, items, omitted=exc.omitted)


def invalid_observations(exc: ObservationError) -> ApiError:
    """422 per problem at `body.observations.<i>...`, e.g. an unknown node or affordance."""
    items = [error_item(("body", *p.loc), p.msg, "observation_invalid") for p in exc.problems]
    return ApiError(422, items, omitted=exc.omitted)


def graph_too_large(exc: GraphTooLargeError) -> ApiError:
    """413: the graph has more nodes than `CECI_MAX_NODES`."""
    return _one(413, ("body", "graph", "nodes"), str(exc), "graph_too_large")


def task_not_understood(exc: TaskParseError) -> ApiError:
    """422 for a task the parser cannot map, with what it understood and what is supported."""
    msg = f"{exc.reason}; `supported` lists the categories, affordances and example phrases"
    extra = {"understood": dict(exc.understood), "supported": exc.supported}
    return _one(422, ("body", "task"), msg, "task_not_understood", extra)


def invalid_start(exc: StartError) -> ApiError:
    """422 at `body.start.<node|position>` (an unknown node is a bad field, not a 404)."""
    return _one(422, ("body", "start", exc.field), str(exc), "start_invalid")


def invalid_options(exc: OptionsError) -> ApiError:
    """422 per problem, e.g. `body.options.visited.<id>` for a node not in the graph."""
    items = [error_item(("body", *p.loc), p.msg, "options_invalid") for p in exc.problems]
    return ApiError(422, items, omitted=exc.omitted)


def plan_failed(exc: PlannerError) -> ApiError:
    """422 for any other planner input error."""
    return _one(422, ("body",), str(exc), "plan_invalid")


def missing_extra(exc: MissingExtraError) -> ApiError:
    """422 at `body.graph`: the graph needs an optional package that is not installed."""
    return _one(422, ("body", "graph"), str(exc), "missing_extra")


def invalid_labelspace(exc: LabelSpaceError) -> ApiError:
    """422 at `body.labelspace`: a label space name that is not configured."""
    return _one(422, ("body", "labelspace"), str(exc), "labelspace_invalid")


def invalid_body(items: list[dict[str, Any]], omitted: int = 0) -> ApiError:
    """422 for body values the JSON decoder or the input limits refuse (items name the field)."""
    return ApiError(422, items, omitted=omitted)


def plan_too_large(exc: PlanTooLargeError) -> ApiError:
    """413: planning this request would exceed a work limit (`planner.limits`)."""
    return _one(413, ("body", "graph"), str(exc), "plan_too_large")


def work_stopped(exc: WorkCancelled) -> ApiError:
    """504 for work stopped by its time limit (its client usually has the 504 already)."""
    return _one(504, (), f"the request was stopped before it finished ({exc})", "timeout")


def not_ready() -> ApiError:
    """503 while the model is not loaded."""
    return _one(503, (), "the model is not loaded yet", "not_ready")


def unauthorized(reason: str, challenge: str) -> ApiError:
    """401 for a missing or wrong bearer token (CECI_API_TOKEN), with its `WWW-Authenticate`."""
    headers = {"WWW-Authenticate": challenge}
    return _one(401, ("header", "authorization"), reason, "unauthorized", headers=headers)


def overloaded(msg: str, retry_after_s: int) -> ApiError:
    """503 for a request shed by the concurrency limit, with `Retry-After`."""
    msg = f"{msg}; retry after {retry_after_s} s"
    return _one(503, (), msg, "overloaded", headers={"Retry-After": str(retry_after_s)})


def timed_out(limit_s: float) -> ApiError:
    """504 for a request that ran past CECI_REQUEST_TIMEOUT_S."""
    msg = f"the request took longer than {limit_s:g} s (CECI_REQUEST_TIMEOUT_S) and was abandoned"
    return _one(504, (), msg, "timeout")


def body_too_large(limit: int) -> ApiError:
    """413 for a body over CECI_MAX_BODY_BYTES; the connection closes."""
    msg = f"request body is larger than {limit} bytes (CECI_MAX_BODY_BYTES)"
    return _one(413, ("body",), msg, "body_too_large", headers=_CLOSE)


def bad_content_length(value: str) -> ApiError:
    """400 for a Content-Length that is not a non-negative integer; the connection closes."""
    msg = f"Content-Length header {value!r} is not a non-negative integer"
    return _one(400, ("header", "content-length"), msg, "bad_header", headers=_CLOSE)


def shutting_down(request_id: str | None, retry_after_s: int) -> ApiError:
    """503 for a request still running when the shutdown grace (CECI_SHUTDOWN_GRACE_S) ends."""
    msg = (
        f"the server is shutting down and stopped this request (request id {request_id}); "
        f"retry after {retry_after_s} s, on this server once it is back or on another"
    )
    headers = {"Retry-After": str(retry_after_s)}
    return _one(503, (), msg, "shutting_down", {"request_id": request_id}, headers)


def body_timeout(limit_s: float) -> ApiError:
    """408 for a body that did not arrive within CECI_BODY_TIMEOUT_S; the connection closes."""
    msg = (
        f"the request body did not arrive within {limit_s:g} s (CECI_BODY_TIMEOUT_S); "
        "send it at once, after the headers"
    )
    return _one(408, ("body",), msg, "body_timeout", headers=_CLOSE)


def bad_host(host: str | None, allowed: Sequence[str]) -> ApiError:
    """400 for a Host header outside CECI_ALLOWED_HOSTS (DNS-rebinding protection)."""
    shown = repr(_clip(host, 100)) if host is not None else "none"
    msg = (
        f"Host header {shown} is not one this service answers to (CECI_ALLOWED_HOSTS: "
        f"{', '.join(allowed)})"
    )
    return _one(400, ("header", "host"), msg, "bad_host")


def internal_error(request_id: str | None) -> ApiError:
    """500 for an unexpected server fault; the request id finds its logged traceback."""
    msg = (
        f"internal server error (request id {request_id}); the traceback is in the service log "
        "under this id"
    )
    return _one(500, (), msg, "internal_error", {"request_id": request_id})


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


def validation_error(errors: Sequence[Mapping[str, Any]]) -> ApiError:
    """422 for pydantic's validation errors: the first MAX_ERROR_ITEMS, the rest counted."""
    items = [_validation_item(dict(e)) for e in errors[:MAX_ERROR_ITEMS]]
    return ApiError(422, items, omitted=max(0, len(errors) - MAX_ERROR_ITEMS))
