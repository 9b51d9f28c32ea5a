"""Receive the whole request body before the request competes for anything (pure ASGI): at
most `max_receiving` at once (else 503), within `timeout_s` (else 408), at most `max_bytes`
(else 413, after discarding up to as much again). The body's size goes in the scope
(`errors.BODY_BYTES_KEY`).
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi import client_disconnected, header, send_error

UNBUFFERED_PATHS = frozenset({"/healthz"})
RETRY_AFTER_S = 1


class _TooLarge(Exception):
    """The body passed the limit (and the discard allowance, when `at_once`)."""


class ReceiveBodyMiddleware:
    """Read the body (bounded in size, time and concurrent readers), then call the app."""

    def __init__(
        self,
        app: ASGIApp,
        max_bytes: int,
        timeout_s: float,
        max_receiving: int,
        unbuffered_paths: Iterable[str] = UNBUFFERED_PATHS,
    ):
        if max_bytes < 1 or not timeout_s > 0 or max_receiving < 1:
            raise ValueError("max_bytes and max_receiving must be >= 1 and timeout_s > 0")
        self.app = app
        self.max_bytes = max_bytes
        self.timeout_s = timeout_s
        self.max_receiving = max_receiving
        self.unbuffered_paths = frozenset(unbuffered_paths)
        self.receiving = 0  # requests reading their body now

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("path") in self.unbuffered_paths:
            await self.app(scope, receive, send)
            return
        declared = header(scope, b"content-length")
        length = int(declared) if declared is not None and declared.isdigit() else None
        if (
            length is not None
            and length > self.max_bytes
            and (length > 2 * self.max_bytes or _expects_continue(scope))
        ):
            await send_error(send, errors.body_too_large(self.max_bytes))
            return
        reader = _Reader(receive, self.max_bytes)
        try:
            async with asyncio.timeout(self.timeout_s):
                if await reader.read_one():  # more to come: count it among the readers
                    if self.receiving >= self.max_receiving:
                        msg = (
                            f"server busy: {self.receiving} requests are sending their bodies, "
                            "the most it reads at once (CECI_MAX_RECEIVING)"
                        )
                        await send_error(send, errors.overloaded(msg, RETRY_AFTER_S))
                        return
                    self.receiving += 1
                    try:
                        while await reader.read_one():
                            pass
                    finally:
                        self.receiving -= 1
        except TimeoutError:
            await send_error(send, errors.body_timeout(self.timeout_s))
            return
        except _TooLarge:
            await send_error(send, errors.body_too_large(self.max_bytes))
            return
        if reader.disconnected:  # the client hung up mid-upload: nobody to answer (499)
            client_disconnected(scope)
            return
        body = reader.body()
        scope[errors.BODY_BYTES_KEY] = len(body)
        await self.app(scope, _replay(body, receive), send)


class _Reader:
    """Reads a body message by message: kept while within `max_bytes`, then discarded while
    within twice that (_TooLarge past it, or at the end of an over-limit body)."""

    def __init__(self, receive: Receive, max_bytes: int):
        self.receive = receive
        self.max_bytes = max_bytes
        self.chunks: list[bytes] = []
        self.size = 0
        self.disconnected = False

    async def read_one(self) -> bool:
        """Read one message; whether more of the body follows."""
        message = await self.receive()
        if message["type"] == "http.disconnect":
            self.disconnected = True
            return False
        chunk = message.get("body", b"")
        self.size += len(chunk)
        if self.size <= self.max_bytes:
            self.chunks.append(chunk)
        else:
            self.chunks.clear()  # over the limit: read on, keep nothing
            if self.size > 2 * self.max_bytes:
                raise _TooLarge
        more = bool(message.get("more_body", False))
        if not more and self.size > self.max_bytes:
            raise _TooLarge
        return more

    def body(self) -> bytes:
        return self.chunks[0] if len(self.chunks) == 1 else b"".join(self.chunks)


def _expects_continue(scope: Scope) -> bool:
    value = header(scope, b"expect")
    return value is not None and value.lower() == "100-continue"


def _replay(body: bytes, receive: Receive) -> Receive:
    """A `receive` that gives the whole body once, then whatever the server sends next (the
    disconnect)."""
    pending = True

    async def replay() -> Message:
        nonlocal pending
        if pending:
            pending = False
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay
