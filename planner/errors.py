"""Typed planner errors. Each names what was wrong (field, node id) and what would be accepted."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

from model.graph.errors import ProblemsError


class PlannerError(ValueError):
    """Base class of every error the planner raises on bad input."""


class OptionsError(ProblemsError, PlannerError):
    """PlanOptions are out of range or name nodes that do not exist or have the wrong layer."""

    what = "invalid plan options"


class AffordanceError(ProblemsError, PlannerError):
    """The affordance mapping does not match the graph: missing, unknown or out-of-range entries."""

    what = "invalid affordance estimates"


StartField = Literal["node", "position"]


class StartError(PlannerError):
    """The start is unusable: unknown id, wrong layer, bad position, or no candidate reachable."""

    def __init__(self, msg: str, node_id: str | None = None, field: StartField | None = None):
        self.node_id = node_id
        self.field: StartField = field or ("node" if node_id is not None else "position")
        super().__init__(msg)


class TaskParseError(PlannerError):
    """A task could not be resolved to exactly one (category, affordance)."""

    def __init__(
        self,
        reason: str,
        understood: Mapping[str, Any],
        supported: Mapping[str, Mapping[str, Sequence[str]]],
    ):
        self.reason = reason
        self.understood: dict[str, Any] = dict(understood)
        self.supported: dict[str, dict[str, list[str]]] = {
            c: {a: list(p) for a, p in affs.items()} for c, affs in supported.items()
        }
        listing = "; ".join(
            f"{c}: "
            + ", ".join(f"{a} (e.g. {', '.join(repr(x) for x in p[:2])})" for a, p in affs.items())
            for c, affs in self.supported.items()
        )
        super().__init__(f"{reason}. Supported categories and affordances: {listing}")
