"""One header policy for every HTML response (pure ASGI): the viewer's Content-Security-Policy
(this origin only, `frame-ancestors 'none'`), `X-Content-Type-Options: nosniff` and a referrer
policy. Every other response gets `nosniff` too. The interactive API docs (`/docs`, `/redoc`) are
the one widening: FastAPI's pages load their script and styles from a CDN and start them inline.
"""

from __future__ import annotations

from collections.abc import Iterable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.middleware.asgi import header_value

# Everything a page loads comes from this origin; no inline scripts or styles; never framed.
PAGE_CSP = (
    "default-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; "
    "frame-ancestors 'none'; form-action 'none'"
)
_DOCS_CDN = "https://cdn.jsdelivr.net"
DOCS_CSP = (
    f"default-src 'self'; script-src 'self' 'unsafe-inline' {_DOCS_CDN}; "
    f"style-src 'self' 'unsafe-inline' {_DOCS_CDN} https://fonts.googleapis.com; "
    "font-src 'self' https://fonts.gstatic.com; img-src 'self' data: https:; "
    "worker-src 'self' blob:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'; "
    "form-action 'none'"
)
DOCS_PATHS = frozenset({"/docs", "/docs/oauth2-redirect", "/redoc"})
NOSNIFF = (b"x-content-type-options", b"nosniff")
_HTML_NAMES = {b"content-security-policy", b"x-content-type-options", b"referrer-policy"}


def html_headers(path: str) -> list[tuple[bytes, bytes]]:
    """The headers every HTML response at `path` carries."""
    csp = DOCS_CSP if path in DOCS_PATHS else PAGE_CSP
    return [
        (b"content-security-policy", csp.encode()),
        NOSNIFF,
        (b"referrer-policy", b"no-referrer"),
    ]


class SecurityHeadersMiddleware:
    """Set the policy's headers on each response as it starts (replacing the app's own)."""

    def __init__(self, app: ASGIApp, docs_paths: Iterable[str] = DOCS_PATHS):
        self.app = app
        self.docs_paths = frozenset(docs_paths)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = str(scope.get("path", ""))

        async def secured(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", ()))
                media = (header_value(headers, b"content-type") or "").split(";")[0].strip()
                if media.lower() == "text/html":
                    added = html_headers(path)
                    names = _HTML_NAMES
                else:
                    added, names = [NOSNIFF], {NOSNIFF[0]}
                kept = [(k, v) for k, v in headers if k.lower() not in names]
                message = {**message, "headers": [*kept, *added]}
            await send(message)

        await self.app(scope, receive, secured)
