"""Structured logs: one JSON line per request, and its request id (`X-Request-ID`)."""

from __future__ import annotations

import asyncio
import logging
import re
import sys
import time
import uuid
from contextvars import ContextVar
from typing import Any

import orjson
from starlette.types import ASGIApp, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi import (
    CLIENT_CLOSED_REQUEST,
    ResponseWatch,
    final_status,
    header,
    send_error,
)

LOGGER_NAME = "ceci"
REQUEST_LOGGER_NAME = "ceci.request"
REQUEST_ID_HEADER = b"x-request-id"
# An incoming id is echoed only when it is short and plain; otherwise a fresh one is made.
_VALID_REQUEST_ID = re.compile(r"[A-Za-z0-9._:\-]{1,128}")
_HANDLER_MARK = "_ceci_json_handler"
SHUTDOWN_RETRY_AFTER_S = 5
_REQUEST_ID: ContextVar[str | None] = ContextVar("ceci_request_id", default=None)


class JsonFormatter(logging.Formatter):
    """Format a record as one JSON object: time, level, logger, message and its `fields`."""

    def format(self, record: logging.LogRecord) -> str:
        line: dict[str, Any] = {
            "ts": round(record.created, 3),
            "level": record.levelname.lower(),
            "logger": record.name,
            "msg": record.getMessage(),
        }
        fields = getattr(record, "fields", None)
        if isinstance(fields, dict):
            line.update(fields)
        if record.exc_info:
            line["exc"] = self.formatException(record.exc_info)
        return orjson.dumps(line, default=str).decode()


def configure_logging(level: str) -> logging.Logger:
    """Give the `ceci` logger one JSON handler on stderr (idempotent) and set its level."""
    logger = logging.getLogger(LOGGER_NAME)
    logger.setLevel(level.upper())
    if not any(getattr(h, _HANDLER_MARK, False) for h in logger.handlers):
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(JsonFormatter())
        setattr(handler, _HANDLER_MARK, True)
        logger.addHandler(handler)
    logger.propagate = False
    return logger


def current_request_id() -> str | None:
    """The id of the request being handled (None outside a request)."""
    return _REQUEST_ID.get()


def request_id_from(scope: Scope) -> str:
    """The client's `X-Request-ID` when it is plain and short, else a new random id."""
    candidate = header(scope, REQUEST_ID_HEADER)
    if candidate is not None and _VALID_REQUEST_ID.fullmatch(candidate):
        return candidate
    return uuid.uuid4().hex


class RequestLogMiddleware:
    """Set the request id, echo it in `X-Request-ID` and log one line per request.

    An exception escaping after a whole response (the 500 handler's) ends here; a request the
    server cancels unanswered (shutdown) gets a JSON 503 with `Retry-After` and its request id."""

    def __init__(self, app: ASGIApp):
        self.app = app
        self.logger = logging.getLogger(REQUEST_LOGGER_NAME)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        request_id = request_id_from(scope)
        token = _REQUEST_ID.set(request_id)
        started = time.perf_counter()
        watch = ResponseWatch(send, [(REQUEST_ID_HEADER, request_id.encode("latin-1"))])
        try:
            await self.app(scope, receive, watch)
        except asyncio.CancelledError:
            if watch.started:
                raise
            await send_error(watch, errors.shutting_down(request_id, SHUTDOWN_RETRY_AFTER_S))
        except Exception:
            if not watch.complete:
                raise
        finally:
            status = final_status(scope, watch.status)
            route = scope.get("route")
            fields = {
                "request_id": request_id,
                "method": scope.get("method"),
                "route": getattr(route, "path", None),
                "path": scope.get("path"),
                "status": status,
                "duration_ms": round((time.perf_counter() - started) * 1000.0, 2),
            }
            if status == CLIENT_CLOSED_REQUEST:  # not our fault: logged at info
                fields["reason"] = "client_disconnected"
            level = logging.ERROR if status >= 500 else logging.INFO
            self.logger.log(level, "request", extra={"fields": fields})
            _REQUEST_ID.reset(token)
