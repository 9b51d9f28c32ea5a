"""Optional bearer-token authentication (pure ASGI middleware), on when CECI_API_TOKEN is set.

Every HTTP route except the public ones (`/healthz`) needs `Authorization: Bearer <token>`; a
missing or wrong token gets 401 with `WWW-Authenticate: Bearer`. Tokens are compared with
`hmac.compare_digest`, in time that does not depend on where they differ.
"""

from __future__ import annotations

import hmac
from collections.abc import Iterable

from starlette.types import ASGIApp, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi_reply import header, send_json

PUBLIC_PATHS = frozenset({"/healthz"})
_REALM = b'Bearer realm="ceci-planner"'


class BearerAuthMiddleware:
    """Reject requests without the configured bearer token (401)."""

    def __init__(self, app: ASGIApp, token: str, public_paths: Iterable[str] = PUBLIC_PATHS):
        if not token:
            raise ValueError("the bearer token must not be empty")
        self.app = app
        self._token = token.encode("utf-8")
        self.public_paths = frozenset(public_paths)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("path") in self.public_paths:
            await self.app(scope, receive, send)
            return
        given = header(scope, b"authorization")
        if given is None:
            await self._refuse(send, "missing Authorization: Bearer <token> header", _REALM)
            return
        scheme, _, credentials = given.partition(" ")
        if scheme.lower() != "bearer" or not hmac.compare_digest(
            credentials.strip().encode("latin-1"), self._token
        ):
            await self._refuse(
                send, "wrong bearer token (CECI_API_TOKEN)", _REALM + b', error="invalid_token"'
            )
            return
        await self.app(scope, receive, send)

    @staticmethod
    async def _refuse(send: Send, reason: str, challenge: bytes) -> None:
        await send_json(send, 401, errors.unauthorized(reason), [(b"www-authenticate", challenge)])
