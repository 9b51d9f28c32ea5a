"""Load shedding (pure ASGI middleware): at most `max_concurrency` requests run and `max_queue`
wait; any beyond, or waiting past `queue_timeout_s`, get 503 with `Retry-After`. `/healthz` is
never limited; the counts go to a `LoadCounters`.
"""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

from starlette.types import ASGIApp, Receive, Scope, Send

from service.api import errors
from service.api.middleware.asgi import send_error
from service.api.middleware.load_counters import LoadCounters

UNLIMITED_PATHS = frozenset({"/healthz"})
RETRY_AFTER_S = 1


class ConcurrencyLimitMiddleware:
    """Admit up to `max_concurrency` running and `max_queue` waiting requests; shed the rest."""

    def __init__(
        self,
        app: ASGIApp,
        max_concurrency: int,
        max_queue: int,
        queue_timeout_s: float,
        unlimited_paths: Iterable[str] = UNLIMITED_PATHS,
        counters: LoadCounters | None = None,
    ):
        if max_concurrency < 1 or max_queue < 0:
            raise ValueError("max_concurrency must be >= 1 and max_queue >= 0")
        self.app = app
        self.max_concurrency = max_concurrency
        self.max_queue = max_queue
        self.queue_timeout_s = queue_timeout_s
        self.unlimited_paths = frozenset(unlimited_paths)
        self.counters = counters if counters is not None else LoadCounters()
        self._slots: asyncio.Semaphore | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def admitted(self) -> int:
        """Requests running or waiting."""
        return self.counters.running + self.counters.waiting

    def _semaphore(self) -> asyncio.Semaphore:
        loop = asyncio.get_running_loop()
        if self._slots is None or self._loop is not loop:  # a new event loop (e.g. in tests)
            self._slots, self._loop = asyncio.Semaphore(self.max_concurrency), loop
        return self._slots

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("path") in self.unlimited_paths:
            await self.app(scope, receive, send)
            return
        counters = self.counters
        if self.admitted >= self.max_concurrency + self.max_queue:
            counters.shed_queue_full += 1
            await self._shed(
                send,
                f"server busy: {counters.running} requests running and "
                f"{counters.waiting} waiting, the most it holds "
                "(CECI_MAX_CONCURRENCY, CECI_MAX_QUEUE)",
            )
            return
        counters.waiting += 1
        waiting = True
        try:
            slots = self._semaphore()
            try:
                await asyncio.wait_for(slots.acquire(), timeout=self.queue_timeout_s)
            except TimeoutError:
                counters.waiting -= 1
                waiting = False
                counters.shed_queue_timeout += 1
                await self._shed(
                    send,
                    f"server busy: no free slot within {self.queue_timeout_s:g} s "
                    "(CECI_REQUEST_TIMEOUT_S)",
                )
                return
            counters.waiting -= 1
            waiting = False
            counters.running += 1
            try:
                await self.app(scope, receive, send)
            finally:
                counters.running -= 1
                slots.release()
        finally:
            if waiting:  # cancelled while waiting
                counters.waiting -= 1

    @staticmethod
    async def _shed(send: Send, msg: str) -> None:
        await send_error(send, errors.overloaded(msg, RETRY_AFTER_S))
