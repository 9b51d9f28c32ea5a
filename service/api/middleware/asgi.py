"""What our pure ASGI middleware share: a watching `send`, sending an `ApiError` first, headers,
and the status of a request whose client hung up (499)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from starlette.types import Message, Scope, Send

from service.api.errors import ApiError

# nginx's status for a client that closed the connection before the answer: never a 5xx.
CLIENT_CLOSED_REQUEST = 499
DISCONNECTED_KEY = "ceci.client_disconnected"


class ResponseWatch:
    """A `send` that records the response's status and end, can replace headers
    (`set_headers`) and, once `muted`, drops every later message."""

    __slots__ = ("_send", "_set_headers", "_set_names", "complete", "muted", "status")

    def __init__(self, send: Send, set_headers: Sequence[tuple[bytes, bytes]] = ()):
        self._send = send
        self._set_headers = list(set_headers)
        self._set_names = {name for name, _ in self._set_headers}
        self.status: int | None = None  # set by `http.response.start`
        self.complete = False  # the last body message was sent
        self.muted = False

    @property
    def started(self) -> bool:
        return self.status is not None

    async def __call__(self, message: Message) -> None:
        if self.muted:
            return
        kind = message["type"]
        if kind == "http.response.start":
            self.status = int(message["status"])
            if self._set_headers:
                kept = [
                    (k, v)
                    for k, v in message.get("headers", ())
                    if k.lower() not in self._set_names
                ]
                message = {**message, "headers": [*kept, *self._set_headers]}
        await self._send(message)
        if kind == "http.response.body" and not message.get("more_body", False):
            self.complete = True


async def send_error(send: Send, error: ApiError, close: bool = True) -> None:
    """Send `error` as a whole response. `close`: the request body may be unread."""
    body = error.body()
    headers = [
        (b"content-type", b"application/json"),
        (b"content-length", str(len(body)).encode()),
    ]
    if close:
        headers.append((b"connection", b"close"))
    headers += [
        (k.lower().encode("latin-1"), v.encode("latin-1"))
        for k, v in (error.headers or {}).items()
        if not (close and k.lower() == "connection")
    ]
    await send({"type": "http.response.start", "status": error.status_code, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def header(scope: Scope, name: bytes) -> str | None:
    """The first value of request header `name` (lower-case bytes), stripped; None if absent."""
    return header_value(scope.get("headers", ()), name)


def header_value(headers: Iterable[tuple[bytes, bytes]], name: bytes) -> str | None:
    """The first value of header `name` (lower-case bytes) in `headers`, stripped; None if absent."""
    for key, value in headers:
        if key.lower() == name:
            return bytes(value).decode("latin-1").strip()
    return None


def client_disconnected(scope: Scope) -> None:
    """Mark the request as given up by its client before any answer (counted as 499)."""
    scope[DISCONNECTED_KEY] = True


def final_status(scope: Scope, status: int | None) -> int:
    """The status a request is counted and logged with: its response's, else 499 when the
    client hung up first, else 500."""
    if status is not None:
        return status
    return CLIENT_CLOSED_REQUEST if scope.get(DISCONNECTED_KEY) else 500
