"""Validation errors shared by the graph core and the planner: one problem list, raised once."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

Loc = tuple[str | int, ...]


@dataclass(frozen=True, slots=True)
class Problem:
    """One problem; `loc` says where, e.g. ("nodes", "chair_1", "position") or ("edges", 0)."""

    loc: Loc
    msg: str
    kind: str | None = None

    def __str__(self) -> str:
        return f"{'.'.join(str(p) for p in self.loc)}: {self.msg}"


# An error lists at most this many problems; the rest are counted (`ProblemsError.omitted`).
MAX_PROBLEMS = 100


class ProblemsError(ValueError):
    """An error listing the problems found, raised once; `what` says what was invalid."""

    what = "invalid input"

    def __init__(self, problems: Iterable[Problem], omitted: int = 0):
        kept: list[Problem] = []
        for p in problems:
            if len(kept) < MAX_PROBLEMS:
                kept.append(p)
            else:
                omitted += 1
        self.problems: list[Problem] = kept
        self.omitted = omitted
        total = len(kept) + omitted
        super().__init__(
            f"{self.what} ({total} problem(s)): "
            + "; ".join(str(p) for p in kept[:20])
            + (" ..." if total > 20 else "")
        )

    @property
    def total(self) -> int:
        """Problems found: those listed and those omitted."""
        return len(self.problems) + self.omitted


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
