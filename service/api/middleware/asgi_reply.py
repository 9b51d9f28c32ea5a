"""Send a complete JSON error response from pure ASGI middleware (before the app has run)."""

from __future__ import annotations

from collections.abc import Sequence

from starlette.types import Scope, Send


async def send_json(
    send: Send,
    status: int,
    body: bytes,
    headers: Sequence[tuple[bytes, bytes]] = (),
    close: bool = True,
) -> None:
    """Send `body` (JSON bytes) with `status`. `close`: the request body may be unread."""
    base = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
    ]
    if close:
        base.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": [*base, *headers]})
    await send({"type": "http.response.body", "body": body})


def header(scope: Scope, name: bytes) -> str | None:
    """The first value of request header `name` (lower-case bytes), stripped; None if absent."""
    for key, value in scope.get("headers", ()):
        if key.lower() == name:
            return bytes(value).decode("latin-1").strip()
    return None
