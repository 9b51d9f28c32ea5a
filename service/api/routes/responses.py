"""The error responses each route documents in the OpenAPI (status → description and body)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from service.api.schemas.responses import ErrorResponse


class InternalErrorResponse(ErrorResponse):
    """An unexpected server fault."""

    request_id: str | None = Field(description="The X-Request-ID the logged traceback is under.")


class UnavailableResponse(ErrorResponse):
    """The service cannot take the request now."""

    request_id: str | None = Field(default=None, description="Shutdown only: the X-Request-ID.")


Responses = dict[int | str, dict[str, Any]]

UNAUTHORIZED: Responses = {
    401: {
        "model": ErrorResponse,
        "description": "Missing or wrong `Authorization: Bearer <token>` (with CECI_API_TOKEN).",
    }
}
BAD_HOST: Responses = {
    400: {
        "model": ErrorResponse,
        "description": "A `Host` outside CECI_ALLOWED_HOSTS, or a malformed Content-Length.",
    }
}
SERVER_FAULTS: Responses = {
    500: {
        "model": InternalErrorResponse,
        "description": "Unexpected server fault; `request_id` finds the logged traceback.",
    },
    503: {
        "model": UnavailableResponse,
        "description": "Model not loaded, server busy (CECI_MAX_CONCURRENCY, CECI_MAX_QUEUE, "
        "CECI_MAX_RECEIVING) or shutting down; retry after `Retry-After` seconds.",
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
        "description": "Body over CECI_MAX_BODY_BYTES, graph over CECI_MAX_NODES, or a plan "
        "over the planner's work limits (`plan_too_large`).",
    },
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: each item names the field, node id or edge; at most "
        "100 are listed, and a last `more_problems` item counts the rest.",
    },
    **SERVER_FAULTS,
}
