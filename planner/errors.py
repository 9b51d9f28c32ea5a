"""Typed planner errors. Each names what was wrong (field, node id) and what would be accepted."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal


class PlannerError(ValueError):
    """Base class of every error the planner raises on bad input."""


@dataclass(frozen=True, slots=True)
class FieldProblem:
    """One problem with one input field, e.g. ("options", "max_targets") or ("affordances", "o3")."""

    loc: tuple[str, ...]
    msg: str

    def __str__(self) -> str:
        return f"{'.'.join(self.loc)}: {self.msg}"


class _ProblemsError(PlannerError):
    """A planner error that lists every problem found, raised once."""

    what = "invalid input"

    def __init__(self, problems: Iterable[FieldProblem]):
        self.problems: list[FieldProblem] = list(problems)
        super().__init__(
            f"{self.what} ({len(self.problems)} problem(s)): "
            + "; ".join(str(p) for p in self.problems[:20])
            + (" ..." if len(self.problems) > 20 else "")
        )


class OptionsError(_ProblemsError):
    """PlanOptions are out of range or name nodes that do not exist or have the wrong layer."""

    what = "invalid plan options"


class AffordanceError(_ProblemsError):
    """The affordance mapping does not match the graph: missing, unknown or out-of-range entries."""

    what = "invalid affordance estimates"


StartField = Literal["node", "position"]


class StartError(PlannerError):
    """The start is unusable: unknown id, wrong layer, bad position, or no candidate reachable.

    `field` names the start field at fault: by default `"node"` when a node id is given, else
    `"position"`.
    """

    def __init__(self, msg: str, node_id: str | None = None, field: StartField | None = None):
        self.node_id = node_id
        self.field: StartField = field or ("node" if node_id is not None else "position")
        super().__init__(msg)


class TaskParseError(PlannerError):
    """A task could not be resolved to exactly one (category, affordance).

    `understood` is a JSON-ready account of what the parser matched; `supported` maps each
    category to {affordance: [example phrases]}.
    """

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
