"""The error responses each route documents in the OpenAPI (status → description and body)."""

from __future__ import annotations

from typing import Any

from pydantic import Field

from service.api.schemas import ErrorResponse


class InternalErrorResponse(ErrorResponse):
    """An unexpected server fault."""

    request_id: str | None = Field(
        description="The request's X-Request-ID; the service log holds the traceback under it."
    )


Responses = dict[int | str, dict[str, Any]]

UNAUTHORIZED: Responses = {
    401: {
        "model": ErrorResponse,
        "description": "Missing or wrong `Authorization: Bearer <token>` (only when the service "
        "runs with CECI_API_TOKEN).",
    }
}
SERVER_FAULTS: Responses = {
    500: {
        "model": InternalErrorResponse,
        "description": "Unexpected server fault; `request_id` finds the logged traceback.",
    },
    503: {
        "model": ErrorResponse,
        "description": "The model is not loaded yet, or the server is busy (more than "
        "CECI_MAX_CONCURRENCY running and CECI_MAX_QUEUE waiting): retry after `Retry-After` "
        "seconds.",
        "headers": {
            "Retry-After": {
                "description": "Seconds to wait before retrying (sent when busy).",
                "schema": {"type": "integer"},
            }
        },
    },
    504: {
        "model": ErrorResponse,
        "description": "The request took longer than CECI_REQUEST_TIMEOUT_S.",
    },
}
META_ERRORS: Responses = {**UNAUTHORIZED, **SERVER_FAULTS}
GRAPH_ERRORS: Responses = {
    **UNAUTHORIZED,
    413: {
        "model": ErrorResponse,
        "description": "Body over CECI_MAX_BODY_BYTES or graph over CECI_MAX_NODES.",
    },
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: each item names the field, node id or edge. This "
        "includes NaN, Infinity and overflowing numbers, JSON nested over 1024 levels, ids and "
        "labels over CECI_MAX_NAME_CHARS characters or holding control characters, and "
        "coordinates beyond ±CECI_MAX_COORDINATE_M metres.",
    },
    **SERVER_FAULTS,
}
