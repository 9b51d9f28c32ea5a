"""Where a request's work runs: on the event loop up to `CECI_INLINE_MAX_BYTES`, else a thread."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request

T = TypeVar("T")
_INLINE_KEY = "ceci.inline"  # scope key: whether this request's work runs on the event loop


def mark_body_size(request: Request, size: int, inline_max_bytes: int) -> bool:
    """Record whether a request whose body has `size` bytes runs inline; returns that."""
    inline = size <= inline_max_bytes
    request.scope[_INLINE_KEY] = inline
    return inline


async def run_job(request: Request, job: Callable[[], T]) -> T:
    """`job()` on the event loop for a small body (see `mark_body_size`), else in a thread."""
    if request.scope.get(_INLINE_KEY, False):
        return job()
    return await run_in_threadpool(job)
