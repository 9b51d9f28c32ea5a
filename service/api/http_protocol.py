"""uvicorn's httptools protocol plus a header deadline (`CECI_HEADER_TIMEOUT_S`: silence closes,
partial headers get 408) and a header size cap (`CECI_MAX_HEADER_BYTES`: 431). A `--workers`
process reads the limits from the `CECI_*` environment.
"""

from __future__ import annotations

import asyncio
from typing import Any, ClassVar

import orjson
from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

PROTOCOL_PATH = "service.api.http_protocol:GuardedHttpToolsProtocol"


def _raw_error(status: bytes, kind: str, msg: str) -> bytes:
    body = orjson.dumps({"detail": [{"loc": ["header"], "msg": msg, "type": kind}]})
    head = b"HTTP/1.1 %s\r\ncontent-type: application/json\r\ncontent-length: %d\r\n"
    return head % (status, len(body)) + b"connection: close\r\n\r\n" + body


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """HttpToolsProtocol plus a header deadline and a header size cap (class attributes)."""

    header_timeout_s: ClassVar[float | None] = None  # None: from the CECI_* settings
    max_header_bytes: ClassVar[int | None] = None

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        cls = type(self)
        if cls.header_timeout_s is None or cls.max_header_bytes is None:
            from service.api.config import Settings

            settings = Settings()
            cls.header_timeout_s = settings.header_timeout_s
            cls.max_header_bytes = settings.max_header_bytes
        self._header_timer: asyncio.TimerHandle | None = None
        self._header_bytes = 0
        self._started = False  # bytes of the current request's headers arrived
        self._refused = False

    # ------------------------------------------------------------------ the deadline
    def _arm(self) -> None:
        if self._header_timer is None:
            assert self.header_timeout_s is not None
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._headers_late)

    def _disarm(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_late(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self._started:
            msg = (
                f"the request headers did not arrive within {self.header_timeout_s:g} s "
                "(CECI_HEADER_TIMEOUT_S)"
            )
            self.transport.write(_raw_error(b"408 Request Timeout", "header_timeout", msg))
        self.transport.close()

    def _refuse(self) -> None:
        if self._refused:
            return
        self._refused = True
        self._disarm()
        msg = f"the request headers are larger than {self.max_header_bytes} bytes"
        msg += " (CECI_MAX_HEADER_BYTES)"
        self.transport.write(_raw_error(b"431 Request Header Fields Too Large", "headers", msg))
        self.transport.close()

    # ------------------------------------------------------------------ protocol events
    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm()  # a new connection must send a request in time, too

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return
        super().data_received(data)
        if self._header_bytes > (self.max_header_bytes or 0) and not self._refused:
            self._refuse()

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._header_bytes = 0
        self._started = True
        self._arm()

    def on_url(self, url: bytes) -> None:
        self._header_bytes += len(url)
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._header_bytes += len(name) + len(value) + 4
        super().on_header(name, value)

    def on_body(self, body: bytes) -> None:
        if not self._refused:
            super().on_body(body)

    def on_message_complete(self) -> None:
        if not self._refused:
            super().on_message_complete()

    def on_headers_complete(self) -> None:
        self._disarm()
        self._started = False
        if self._header_bytes > (self.max_header_bytes or 0):
            self._refuse()
            return
        super().on_headers_complete()


def configured(header_timeout_s: float, max_header_bytes: int) -> type[GuardedHttpToolsProtocol]:
    """The protocol class with these limits (for a server in this process)."""
    return type(
        "GuardedHttpToolsProtocol",
        (GuardedHttpToolsProtocol,),
        {"header_timeout_s": header_timeout_s, "max_header_bytes": max_header_bytes},
    )
