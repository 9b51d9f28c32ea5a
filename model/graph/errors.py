"""Validation errors shared by the graph core and the planner: one problem list, raised once."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

Loc = tuple[str | int, ...]


@dataclass(frozen=True, slots=True)
class Problem:
    """One problem. `loc` names where it is, e.g. ("nodes", "chair_1", "position") or ("edges", 0).

    `kind` is the error type the service reports for it (default: the error class's own).
    """

    loc: Loc
    msg: str
    kind: str | None = None

    def __str__(self) -> str:
        return f"{'.'.join(str(p) for p in self.loc)}: {self.msg}"


class ProblemsError(ValueError):
    """An error listing every problem found, raised once; `what` says what was invalid."""

    what = "invalid input"

    def __init__(self, problems: Iterable[Problem]):
        self.problems: list[Problem] = list(problems)
        super().__init__(
            f"{self.what} ({len(self.problems)} problem(s)): "
            + "; ".join(str(p) for p in self.problems[:20])
            + (" ..." if len(self.problems) > 20 else "")
        )


class SceneGraphError(ProblemsError):
    """A scene graph (or the JSON document holding one) is invalid."""

    what = "invalid scene graph"


class GraphTooLargeError(ValueError):
    """The graph has more nodes than the configured limit (`GraphLimits.max_nodes`)."""

    def __init__(self, num_nodes: int, limit: int):
        self.num_nodes = num_nodes
        self.limit = limit
        super().__init__(
            f"graph has {num_nodes} nodes; at most {limit} are accepted (CECI_MAX_NODES)"
        )
