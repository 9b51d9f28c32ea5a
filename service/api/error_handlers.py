"""The app's exception handlers: domain exceptions to their `ApiError`, FastAPI's errors in the
same shape, anything else a 500 with the request id. `install` registers them.
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException
from starlette.middleware.body_limit import MAX_BODY_SIZE_SCOPE_KEY

from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.interop.extras import MissingExtraError
from planner import AffordanceError, OptionsError, PlannerError, StartError, TaskParseError
from planner.limits import PlanTooLargeError, WorkCancelled
from service.api.errors import (
    ApiError,
    body_too_large,
    error_item,
    error_response,
    graph_too_large,
    internal_error,
    invalid_body,
    invalid_graph,
    invalid_options,
    invalid_start,
    missing_extra,
    plan_failed,
    plan_too_large,
    task_not_understood,
    validation_error,
    work_stopped,
)
from service.api.middleware.request_log import current_request_id

INTERNAL_ERROR_LOGGER = "ceci.error"

DOMAIN_ERRORS: dict[type[Exception], Callable[[Any], ApiError]] = {
    SceneGraphError: invalid_graph,
    GraphTooLargeError: graph_too_large,
    TaskParseError: task_not_understood,
    StartError: invalid_start,
    OptionsError: invalid_options,
    PlannerError: plan_failed,  # any other planner input error (AffordanceError excepted)
    MissingExtraError: missing_extra,
    PlanTooLargeError: plan_too_large,
    WorkCancelled: work_stopped,
}


def _domain_handler(
    mapping: Callable[[Any], ApiError],
) -> Callable[[Request, Exception], Awaitable[Response]]:
    async def handle(request: Request, exc: Exception) -> Response:
        return error_response(mapping(exc), request=request)

    return handle


async def _handle_api_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ApiError)
    return error_response(exc, request=request)


async def _handle_internal_error(request: Request, exc: Exception) -> Response:
    """Log the traceback under the request id; answer 500 with that id."""
    request_id = current_request_id()
    fields = {
        "request_id": request_id,
        "method": request.scope.get("method"),
        "path": request.scope.get("path"),
        "error": f"{type(exc).__name__}: {exc}",
    }
    logging.getLogger(INTERNAL_ERROR_LOGGER).error(
        "unhandled exception", exc_info=exc, extra={"fields": fields}
    )
    return error_response(internal_error(request_id))


def _is_json(request: Request) -> bool:
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    return media == "application/json" or media.endswith("+json")


async def _handle_validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    error = validation_error(exc.errors())
    items = error.items
    if not _is_json(request) and any(i["loc"] == ["body"] for i in items):
        media = request.headers.get("content-type") or "none"
        items = [
            error_item(
                ("header", "content-type"),
                f"the body must be JSON sent with Content-Type: application/json (got {media})",
                "content_type",
            )
        ]
        error = ApiError(422, items)
    return error_response(error, request=request)


async def _handle_http_error(request: Request, exc: Exception) -> Response:
    """The body limit's 413, 404, 405 and other framework errors, in the same body shape."""
    assert isinstance(exc, HTTPException)
    limit = request.scope.get(MAX_BODY_SIZE_SCOPE_KEY)
    if exc.status_code == 413 and isinstance(limit, int):
        # The route's body limit refused the body. Its limiter replaces any response it sees
        # to a request declaring too long a body with a plain-text 413, so this one is raised
        # past it, for the ApiError handler outside the route to send.
        raise body_too_large(limit) from exc
    if exc.status_code == 400 and isinstance(exc.__cause__, UnicodeDecodeError):
        # FastAPI's "There was an error parsing the body": the bytes are not UTF-8 text.
        msg = f"malformed JSON: the body is not UTF-8 text (byte {exc.__cause__.start})"
        return error_response(invalid_body([error_item(("body",), msg, "json_invalid")]))
    items = [error_item((), str(exc.detail), "http_error")]
    return error_response(ApiError(exc.status_code, items, headers=exc.headers), request=request)


def install(app: FastAPI) -> None:
    """Register every error handler on `app`, once."""
    for exc_class, mapping in DOMAIN_ERRORS.items():
        app.add_exception_handler(exc_class, _domain_handler(mapping))
    # The model and the planner disagree: a server fault, not bad input.
    app.add_exception_handler(AffordanceError, _handle_internal_error)
    app.add_exception_handler(Exception, _handle_internal_error)  # Starlette's 500 handler
    app.add_exception_handler(ApiError, _handle_api_error)
    app.add_exception_handler(HTTPException, _handle_http_error)
    app.add_exception_handler(RequestValidationError, _handle_validation_error)
