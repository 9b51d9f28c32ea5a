"""What the load-shedding and time-limit middleware count (plain ints: one loop writes)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class LoadCounters:
    """Requests running and waiting now, and those shed (503) and timed out (504) since start."""

    running: int = 0
    waiting: int = 0
    shed_queue_full: int = 0
    shed_queue_timeout: int = 0
    timed_out: int = 0
