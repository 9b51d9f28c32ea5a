"""Test-only fault injection (`CECI_FAULT_INJECTION`): a predictor that sleeps and/or raises."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

from model.graph.scene_graph import SceneGraph

LOGGER_NAME = "ceci.fault"


class InjectedFault(RuntimeError):
    """The failure that `error` injects into inference."""


@dataclass(frozen=True, slots=True)
class FaultSpec:
    """What to inject into every prediction."""

    delay_s: float = 0.0
    error: bool = False


def parse_faults(spec: str) -> FaultSpec:
    """Parse `delay=<s>,error`. Raises ValueError naming the item that is not understood."""
    delay, error = 0.0, False
    for raw in spec.split(","):
        item = raw.strip()
        if not item:
            continue
        if item == "error":
            error = True
        elif item.startswith("delay="):
            try:
                delay = float(item.removeprefix("delay="))
            except ValueError:
                delay = -1.0
            if not 0.0 <= delay <= 3600.0:
                raise ValueError(f"fault {item!r}: delay must be 0..3600 seconds")
        else:
            raise ValueError(f"unknown fault {item!r}; expected 'delay=<seconds>' or 'error'")
    return FaultSpec(delay_s=delay, error=error)


class FaultInjectingPredictor:
    """Delegates to a predictor, but `predict` first sleeps `delay_s` and raises if `error`."""

    def __init__(self, inner: Any, faults: FaultSpec):
        self._inner = inner
        self.faults = faults
        self._logger = logging.getLogger(LOGGER_NAME)

    def predict(self, graph: SceneGraph, **options: Any) -> Any:
        if self.faults.delay_s > 0.0:
            self._logger.warning(
                "injected delay starts", extra={"fields": {"delay_s": self.faults.delay_s}}
            )
            from service.api.middleware.timeouts import current_work_budget

            budget = current_work_budget()  # the request's: a 504 or a shutdown ends the wait
            if budget is not None and budget.cancel is not None:
                if budget.cancel.wait(self.faults.delay_s):
                    self._logger.warning("injected delay stopped: the request was cancelled")
            else:
                time.sleep(self.faults.delay_s)
        if self.faults.error:
            raise InjectedFault(f"injected inference fault on a graph of {len(graph)} nodes")
        return self._inner.predict(graph, **options)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)
