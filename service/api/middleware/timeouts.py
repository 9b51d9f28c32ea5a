"""The per-request time limit (pure ASGI middleware): a request not answered within
`timeout_s` gets 504.

Inference runs in a worker thread, which cannot be interrupted. So after the 504 the work is left
to finish, its late response is dropped, and this middleware returns only then: the request keeps
its concurrency slot (see `service.api.middleware.concurrency_limit`) while its thread still computes. A request
whose body has not fully arrived by the deadline is cancelled outright (nothing is computing yet).
"""

from __future__ import annotations

import asyncio
import logging

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi import ResponseWatch, send_error
from service.api.middleware.load_counters import LoadCounters
from service.api.middleware.request_log import current_request_id

LOGGER_NAME = "ceci.timeout"


class RequestTimeoutMiddleware:
    """Answer 504 when the app has not started its response within `timeout_s` seconds."""

    def __init__(self, app: ASGIApp, timeout_s: float, counters: LoadCounters | None = None):
        if not timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        self.app = app
        self.timeout_s = timeout_s
        self.counters = counters if counters is not None else LoadCounters()  # `timed_out`
        self.logger = logging.getLogger(LOGGER_NAME)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        body_received = False

        async def watched_receive() -> Message:
            nonlocal body_received
            message = await receive()
            if message["type"] != "http.request" or not message.get("more_body", False):
                body_received = True
            return message

        watch = ResponseWatch(send)  # muted once the client has its 504
        work = asyncio.ensure_future(self.app(scope, watched_receive, watch))
        try:
            done, _ = await asyncio.wait({work}, timeout=self.timeout_s)
            if done or watch.started:
                await work
                return
            watch.muted = True
            self.counters.timed_out += 1
            await send_error(send, errors.timed_out(self.timeout_s))
            fields = {
                "request_id": current_request_id(),
                "path": scope.get("path"),
                "limit_s": self.timeout_s,
            }
            self.logger.warning("request timed out", extra={"fields": fields})
            if not body_received:
                work.cancel()
            await asyncio.wait({work})
            if not work.cancelled() and work.exception() is not None:
                raise work.exception()  # type: ignore[misc]
        except asyncio.CancelledError:
            work.cancel()
            raise
