"""The per-request time limit (pure ASGI middleware): a request not answered within
`timeout_s` gets 504, and its `WorkBudget` (`work_budget(request)`) is cancelled; the middleware
returns once the work has stopped. A server cancellation (shutdown) cancels the budget too.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from contextvars import ContextVar

from starlette.requests import Request
from starlette.types import ASGIApp, Receive, Scope, Send

from planner.limits import WorkBudget
from service.api import errors
from service.api.middleware.asgi import ResponseWatch, send_error
from service.api.middleware.load_counters import LoadCounters
from service.api.middleware.request_log import current_request_id

LOGGER_NAME = "ceci.timeout"
_BUDGET_KEY = "ceci.work_budget"
_BUDGET: ContextVar[WorkBudget | None] = ContextVar("ceci_work_budget", default=None)


def work_budget(request: Request) -> WorkBudget | None:
    """The budget of this request's work (None outside this middleware, e.g. in unit tests)."""
    budget = request.scope.get(_BUDGET_KEY)
    return budget if isinstance(budget, WorkBudget) else None


def current_work_budget() -> WorkBudget | None:
    """The budget of the request whose work runs in this context (threads included)."""
    return _BUDGET.get()


class RequestTimeoutMiddleware:
    """Answer 504 when the app has not started its response within `timeout_s` seconds."""

    def __init__(self, app: ASGIApp, timeout_s: float, counters: LoadCounters | None = None):
        if not timeout_s > 0:
            raise ValueError("timeout_s must be > 0")
        self.app = app
        self.timeout_s = timeout_s
        self.counters = counters if counters is not None else LoadCounters()  # `timed_out`
        self.logger = logging.getLogger(LOGGER_NAME)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        budget = WorkBudget(time.monotonic() + self.timeout_s, threading.Event())
        scope[_BUDGET_KEY] = budget
        watch = ResponseWatch(send)  # muted once the client has another answer
        token = _BUDGET.set(budget)  # the work task below copies this context
        try:
            work = asyncio.ensure_future(self.app(scope, receive, watch))
        finally:
            _BUDGET.reset(token)
        try:
            done, _ = await asyncio.wait({work}, timeout=self.timeout_s)
            if done or watch.started:
                await work
                return
            watch.muted = True
            self.counters.timed_out += 1
            assert budget.cancel is not None
            budget.cancel.set()
            await send_error(send, errors.timed_out(self.timeout_s))
            fields = {
                "request_id": current_request_id(),
                "path": scope.get("path"),
                "limit_s": self.timeout_s,
            }
            self.logger.warning("request timed out", extra={"fields": fields})
            await asyncio.wait({work})
            if not work.cancelled() and work.exception() is not None:
                raise work.exception()  # type: ignore[misc]
        except asyncio.CancelledError:
            watch.muted = True
            if budget.cancel is not None:
                budget.cancel.set()
            work.cancel()
            raise
