"""The `Host` policy against DNS rebinding: Starlette's `TrustedHostMiddleware`, JSON 400."""

from __future__ import annotations

from collections.abc import Sequence

from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi import header, send_error

_ADMITTED = "ceci.host_admitted"


class _MarkAdmitted:
    """The app behind the policy: marks the scope, so the policy knows it let the request in."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        scope[_ADMITTED] = True
        await self.app(scope, receive, send)


class HostPolicyMiddleware(TrustedHostMiddleware):
    """Answer only requests whose `Host` matches `allowed_hosts`; others get 400 (JSON)."""

    def __init__(self, app: ASGIApp, allowed_hosts: Sequence[str]):
        super().__init__(_MarkAdmitted(app), allowed_hosts=list(allowed_hosts), www_redirect=False)
        self.shown_hosts = list(allowed_hosts)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or self.allow_any:
            await self.app(scope, receive, send)
            return
        refused = False

        async def answer(message: Message) -> None:
            nonlocal refused
            if scope.get(_ADMITTED):
                await send(message)
            elif not refused:  # the library's own 400: ours instead, once
                refused = True
                host = header(scope, b"host")
                await send_error(send, errors.bad_host(host, self.shown_hosts), close=False)

        await super().__call__(scope, receive, answer)
