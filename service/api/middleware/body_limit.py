"""Pure ASGI middleware that rejects request bodies over a byte limit with 413.

A declared `Content-Length` over the limit is refused before any byte is read; otherwise the
body is counted chunk by chunk as it streams in and refused as soon as the count passes the
limit, so an oversized body is never buffered whole nor parsed.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi_reply import header, send_json


class BodyLimitMiddleware:
    """Reject HTTP request bodies larger than `max_body_bytes` (413) before the app sees them."""

    def __init__(self, app: ASGIApp, max_body_bytes: int):
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = header(scope, b"content-length")
        if declared is not None:
            if not declared.isdigit():
                await send_json(send, 400, errors.bad_content_length(declared))
                return
            if int(declared) > self.max_body_bytes:
                await send_json(send, 413, errors.body_too_large(self.max_body_bytes))
                return
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # client went away: let the app see it
                await self.app(scope, _replay(message, receive), send)
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                await send_json(send, 413, errors.body_too_large(self.max_body_bytes))
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body: Message = {"type": "http.request", "body": b"".join(chunks), "more_body": False}
        await self.app(scope, _replay(body, receive), send)


def _replay(first: Message, receive: Receive) -> Receive:
    """A `receive` that returns `first` once, then defers to the server's `receive`."""
    pending = [first]

    async def replay() -> Message:
        if pending:
            return pending.pop()
        return await receive()

    return replay
