"""How much work one plan may do, and how a caller stops it.

A plan is refused (`PlanTooLargeError`, before any work) when its visit order would hold more
than `MAX_ORDER_ROOMS` rooms or its shortest paths n · (V + 2E) exceed `MAX_PATH_WORK`.
`WorkBudget.check()` raises `WorkCancelled` once its deadline passes or its event is set (both
defined in `model.work_budget`, one type for every layer).
"""

from __future__ import annotations

from model.work_budget import WorkBudget, WorkCancelled
from planner.errors import PlannerError

__all__ = [
    "MAX_ORDER_ROOMS",
    "MAX_PATH_WORK",
    "PlanTooLargeError",
    "WorkBudget",
    "WorkCancelled",
    "check_order_rooms",
    "check_path_work",
]

MAX_ORDER_ROOMS = 2_000
MAX_PATH_WORK = 100_000_000


class PlanTooLargeError(PlannerError):
    """Planning would exceed a documented work limit; `limit` names it, `value` is the request's."""

    def __init__(self, what: str, value: int, limit: int, hint: str):
        self.what = what
        self.value = value
        self.limit = limit
        super().__init__(f"{what} is {value:,}; at most {limit:,} are planned ({hint})")


def check_order_rooms(rooms: int) -> None:
    """PlanTooLargeError when the visit order would hold more than MAX_ORDER_ROOMS rooms."""
    if rooms > MAX_ORDER_ROOMS:
        raise PlanTooLargeError(
            "the number of candidate rooms (rooms holding an eligible object of the task's "
            "category)",
            rooms,
            MAX_ORDER_ROOMS,
            "raise options.min_probability, or list searched rooms in options.visited",
        )


def check_path_work(rooms: int, nav_nodes: int, nav_edges: int) -> None:
    """PlanTooLargeError when the shortest paths between `rooms` rooms would do more than
    MAX_PATH_WORK steps on a navigation graph of `nav_nodes` nodes and `nav_edges` edges."""
    work = rooms * (nav_nodes + 2 * nav_edges)
    if work > MAX_PATH_WORK:
        raise PlanTooLargeError(
            f"the shortest-path work, candidate rooms × (navigation nodes + 2 × navigation "
            f"edges) = {rooms:,} × ({nav_nodes:,} + 2 × {nav_edges:,}),",
            work,
            MAX_PATH_WORK,
            "raise options.min_probability, list searched rooms in options.visited, or send "
            "fewer places and adjacent edges",
        )
