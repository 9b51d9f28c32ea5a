"""How a caller stops long work: `WorkBudget.check()` raises `WorkCancelled` once its deadline
passes or its event is set. One type for every layer (the planner re-exports it)."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field


class WorkCancelled(Exception):
    """The caller stopped the work: its deadline passed or its cancel event was set."""


@dataclass(slots=True)
class WorkBudget:
    """A deadline (a `time.monotonic()` value) and/or an event that stop the work when set."""

    deadline: float | None = None
    cancel: threading.Event | None = None
    checks: int = field(default=0)

    def check(self) -> None:
        """Raise WorkCancelled if the work must stop."""
        self.checks += 1
        if self.cancel is not None and self.cancel.is_set():
            raise WorkCancelled("the work was cancelled")
        if self.deadline is not None and time.monotonic() >= self.deadline:
            raise WorkCancelled("the work ran past its deadline")


def check(budget: WorkBudget | None) -> None:
    """`budget.check()`, when there is a budget."""
    if budget is not None:
        budget.check()
