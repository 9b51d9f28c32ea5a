"""Unexpected exceptions (pure ASGI middleware): log the traceback with the request id and
answer 500 with that id in the body, so the process keeps serving and the failure can be found.

It sits inside `RequestLogMiddleware`, which sets `scope["state"]["request_id"]`.
"""

from __future__ import annotations

import logging

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi_reply import send_json

LOGGER_NAME = "ceci.error"


class InternalErrorMiddleware:
    """Turn an exception escaping the app into a logged traceback and a JSON 500."""

    def __init__(self, app: ASGIApp):
        self.app = app
        self.logger = logging.getLogger(LOGGER_NAME)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:
            request_id = scope.get("state", {}).get("request_id")
            fields = {
                "request_id": request_id,
                "method": scope.get("method"),
                "path": scope.get("path"),
                "error": f"{type(exc).__name__}: {exc}",
            }
            self.logger.error("unhandled exception", exc_info=exc, extra={"fields": fields})
            if not started:
                await send_json(send, 500, errors.internal_error(request_id), close=False)
