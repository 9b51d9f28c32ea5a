"""The app's exception handlers: domain and FastAPI errors as `ApiError` bodies, others a 500."""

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
from model.nn.observations import ObservationError
from model.taxonomy.label_space import LabelSpaceError
from planner import AffordanceError, OptionsError, PlannerError, StartError, TaskParseError
from planner.limits import PlanTooLargeError, WorkCancelled
from service.api import errors
from service.api.deps import is_json
from service.api.errors import ApiError, error_item, error_response
from service.api.middleware.request_log import current_request_id

INTERNAL_ERROR_LOGGER = "ceci.error"

DOMAIN_ERRORS: dict[type[Exception], Callable[[Any], ApiError]] = {
    SceneGraphError: errors.invalid_graph,
    ObservationError: errors.invalid_observations,
    GraphTooLargeError: errors.graph_too_large,
    TaskParseError: errors.task_not_understood,
    StartError: errors.invalid_start,
    OptionsError: errors.invalid_options,
    PlannerError: errors.plan_failed,  # any other planner input error (AffordanceError excepted)
    MissingExtraError: errors.missing_extra,
    LabelSpaceError: errors.invalid_labelspace,
    PlanTooLargeError: errors.plan_too_large,
    WorkCancelled: errors.work_stopped,
}


def _domain_handler(
    mapping: Callable[[Any], ApiError],
) -> Callable[[Request, Exception], Awaitable[Response]]:
    async def handle(request: Request, exc: Exception) -> Response:
        return error_response(mapping(exc), request=request)

    return handle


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
    return error_response(errors.internal_error(request_id))


async def _handle_validation_error(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    error = errors.validation_error(exc.errors())
    items = error.items
    if not is_json(request) and any(i["loc"] == ["body"] for i in items):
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
        raise errors.body_too_large(limit) from exc
    if exc.status_code == 400 and isinstance(exc.__cause__, UnicodeDecodeError):
        # FastAPI's "There was an error parsing the body": the bytes are not UTF-8 text.
        msg = f"malformed JSON: the body is not UTF-8 text (byte {exc.__cause__.start})"
        return error_response(errors.invalid_body([error_item(("body",), msg, "json_invalid")]))
    items = [error_item((), str(exc.detail), "http_error")]
    return error_response(ApiError(exc.status_code, items, headers=exc.headers), request=request)


def install(app: FastAPI) -> None:
    """Register every error handler on `app`, once."""
    for exc_class, mapping in DOMAIN_ERRORS.items():
        app.add_exception_handler(exc_class, _domain_handler(mapping))
    # The model and the planner disagree: a server fault, not bad input.
    app.add_exception_handler(AffordanceError, _handle_internal_error)
    app.add_exception_handler(Exception, _handle_internal_error)  # Starlette's 500 handler
    app.add_exception_handler(ApiError, _domain_handler(lambda exc: exc))
    app.add_exception_handler(HTTPException, _handle_http_error)
    app.add_exception_handler(RequestValidationError, _handle_validation_error)
