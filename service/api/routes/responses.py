"""The error responses each route documents in the OpenAPI (status → description and body)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from service.api.schemas.responses import ErrorResponse


class InternalErrorResponse(ErrorResponse):
    """An unexpected server fault."""

    request_id: str | None = Field(
        description="The request's X-Request-ID; the service log holds the traceback under it."
    )


class UnavailableResponse(ErrorResponse):
    """The service cannot take the request now."""

    request_id: str | None = Field(
        default=None,
        description="Shutdown only: the request's X-Request-ID (the request was stopped).",
    )


Responses = dict[int | str, dict[str, Any]]

UNAUTHORIZED: Responses = {
    401: {
        "model": ErrorResponse,
        "description": "Missing or wrong `Authorization: Bearer <token>` (only when the service "
        "runs with CECI_API_TOKEN).",
    }
}
BAD_HOST: Responses = {
    400: {
        "model": ErrorResponse,
        "description": "A `Host` header outside CECI_ALLOWED_HOSTS (by default, a service bound "
        "to loopback answers only `localhost`, `127.0.0.1` and `::1`), or a malformed "
        "Content-Length.",
    }
}
SERVER_FAULTS: Responses = {
    500: {
        "model": InternalErrorResponse,
        "description": "Unexpected server fault; `request_id` finds the logged traceback.",
    },
    503: {
        "model": UnavailableResponse,
        "description": "The model is not loaded yet, the server is busy (more than "
        "CECI_MAX_CONCURRENCY running and CECI_MAX_QUEUE waiting, or CECI_MAX_RECEIVING "
        "bodies arriving), or it is shutting down and stopped the request when "
        "CECI_SHUTDOWN_GRACE_S ended (with `request_id`): retry after `Retry-After` seconds.",
        "headers": {
            "Retry-After": {
                "description": "Seconds to wait before retrying (sent when busy or stopping).",
                "schema": {"type": "integer"},
            }
        },
    },
    504: {
        "model": ErrorResponse,
        "description": "The request took longer than CECI_REQUEST_TIMEOUT_S.",
    },
}
META_ERRORS: Responses = {**BAD_HOST, **UNAUTHORIZED, **SERVER_FAULTS}
GRAPH_ERRORS: Responses = {
    **BAD_HOST,
    **UNAUTHORIZED,
    408: {
        "model": ErrorResponse,
        "description": "The body did not arrive within CECI_BODY_TIMEOUT_S of the headers.",
    },
    413: {
        "model": ErrorResponse,
        "description": "Body over CECI_MAX_BODY_BYTES, graph over CECI_MAX_NODES, or (POST "
        "/plan) a plan over the planner's work limits (`plan_too_large`: more than 2,000 "
        "candidate rooms, or too much shortest-path work).",
    },
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: each item names the field, node id or edge. This "
        "includes NaN, Infinity and overflowing numbers, JSON nested over 1024 levels, ids and "
        "labels over CECI_MAX_NAME_CHARS characters or holding control characters (ids also "
        "invisible format characters), and coordinates beyond ±CECI_MAX_COORDINATE_M metres. "
        "At most 100 items are listed (within the request's size); a last `more_problems` "
        "item counts the rest.",
    },
    **SERVER_FAULTS,
}
