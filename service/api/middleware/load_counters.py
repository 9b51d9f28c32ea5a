"""What the load-shedding and time-limit middleware count, for the metrics to read.

`service.api.app` gives one `LoadCounters` to `ConcurrencyLimitMiddleware` and
`RequestTimeoutMiddleware`, which update it as requests come and go; `service.api.metrics`
reads it when it is scraped. Plain integers, no locks: each process runs one event loop and
only the middleware, on that loop, write them.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class LoadCounters:
    """Requests running (holding a concurrency slot) and waiting for one now, and the totals
    shed with 503 (`shed_queue_full`: the queue was full; `shed_queue_timeout`: no slot in
    time) and cut off with 504 (`timed_out`) since start."""

    running: int = 0
    waiting: int = 0
    shed_queue_full: int = 0
    shed_queue_timeout: int = 0
    timed_out: int = 0
