"""Optional bearer-token authentication, on when CECI_API_TOKEN is set: every route but the
public ones needs `Authorization: Bearer <token>` (401 otherwise), compared in constant time.
"""

from __future__ import annotations

import hmac
from collections.abc import Iterable

from fastapi.security import HTTPBearer
from starlette.authentication import (
    AuthCredentials,
    AuthenticationBackend,
    AuthenticationError,
    BaseUser,
    SimpleUser,
)
from starlette.requests import HTTPConnection
from starlette.responses import Response

from service.api import errors

PUBLIC_PATHS = frozenset({"/healthz"})
_REALM = 'Bearer realm="ceci-planner"'


class TokenRefused(AuthenticationError):
    """A missing or wrong token: `reason` for the body, `challenge` for `WWW-Authenticate`."""

    def __init__(self, reason: str, challenge: str):
        super().__init__(reason)
        self.reason = reason
        self.challenge = challenge


class BearerTokenBackend(AuthenticationBackend):
    """Admit requests that carry the configured bearer token, and those to public paths."""

    def __init__(
        self,
        token: str,
        public_paths: Iterable[str] = PUBLIC_PATHS,
        public_prefixes: Iterable[str] = (),
    ):
        if not token:
            raise ValueError("the bearer token must not be empty")
        self._token = token.encode("utf-8")
        self.public_paths = frozenset(public_paths)
        self.public_prefixes = tuple(public_prefixes)
        self._scheme = HTTPBearer(auto_error=False)

    async def authenticate(self, conn: HTTPConnection) -> tuple[AuthCredentials, BaseUser] | None:
        path = conn.scope.get("path", "")
        if path in self.public_paths or (
            self.public_prefixes and path.startswith(self.public_prefixes)
        ):
            return None
        if "authorization" not in conn.headers:
            raise TokenRefused("missing Authorization: Bearer <token> header", _REALM)
        given = await self._scheme(conn)  # None unless `Bearer <credentials>`
        if given is None or not hmac.compare_digest(
            given.credentials.encode("latin-1"), self._token
        ):
            raise TokenRefused(
                "wrong bearer token (CECI_API_TOKEN)", _REALM + ', error="invalid_token"'
            )
        return AuthCredentials(["api"]), SimpleUser("api-client")


def refuse(conn: HTTPConnection, exc: AuthenticationError) -> Response:
    """The 401 for a refused token."""
    assert isinstance(exc, TokenRefused)
    return errors.error_response(errors.unauthorized(exc.reason, exc.challenge), close=True)
