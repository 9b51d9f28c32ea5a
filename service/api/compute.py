"""Where a request's work runs: on the event loop only when its cost is small and fixed, else in a
worker thread. Inline means a body up to `CECI_INLINE_MAX_BYTES`, in our own graph format, with
no explanations and no label the open vocabulary has not looked up yet (that work grows with the
number of distinct unknown labels, not with the body's size). Worker threads are bounded by
`CECI_WORK_THREADS`."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import anyio.to_thread
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request

from model.graph.scene_graph import SceneGraph

T = TypeVar("T")
_INLINE_KEY = "ceci.inline"  # scope key: whether this request's work runs on the event loop


def mark_body_size(request: Request, size: int, inline_max_bytes: int) -> bool:
    """Record whether a request whose body has `size` bytes may run inline; returns that."""
    inline = size <= inline_max_bytes
    request.scope[_INLINE_KEY] = inline
    return inline


def mark_work(request: Request, body: Any, predictor: Any = None) -> None:
    """Send the request's job to a thread unless its work is fixed and small: `body.graph` is a
    `SceneGraph` (other formats are converted in the job), no `explain`, and with `use_labels`
    no label needing an open-vocabulary lookup (`predictor` None: no estimate is made)."""
    if not request.scope.get(_INLINE_KEY, False):
        return
    graph = body.graph
    inline = isinstance(graph, SceneGraph) and not getattr(body, "explain", False)
    if inline and predictor is not None and getattr(body, "use_labels", False):
        inline = not predictor.labels.needs_lookups(predictor.mapping, graph)
    request.scope[_INLINE_KEY] = inline


def runs_inline(request: Request) -> bool:
    """Whether this request's job runs on the event loop."""
    return bool(request.scope.get(_INLINE_KEY, False))


async def in_worker(request: Request, fn: Callable[..., T], *args: Any) -> T:
    """`fn(*args)` in a worker thread, at most `CECI_WORK_THREADS` of them at once (the app's
    limiter, made in its lifespan): fewer threads holding the GIL keep the event loop prompt."""
    limiter = getattr(request.app.state, "work_limiter", None)
    if limiter is None:  # no lifespan ran (a bare app in a test)
        return await run_in_threadpool(fn, *args)
    return await anyio.to_thread.run_sync(fn, *args, limiter=limiter)


async def run_job(request: Request, job: Callable[[], T]) -> T:
    """`job()` on the event loop when `mark_body_size` and `mark_work` allow it, else in a
    worker thread (`in_worker`)."""
    if runs_inline(request):
        return job()
    return await in_worker(request, job)
