"""Task parsing, travel cost, target ranking and room visit order (no torch, no FastAPI)."""

from planner.errors import (
    AffordanceError,
    OptionsError,
    PlannerError,
    StartError,
    TaskParseError,
)
from planner.plan import Plan, PlanOptions, make_plan
from planner.ranking import score
from planner.task import Task, parse_task
from planner.travel_cost import CostMode, StartNode, StartPosition, TravelCosts
from planner.visit_order.problem import Objective

__all__ = [
    "AffordanceError",
    "CostMode",
    "Objective",
    "OptionsError",
    "Plan",
    "PlanOptions",
    "PlannerError",
    "StartError",
    "StartNode",
    "StartPosition",
    "Task",
    "TaskParseError",
    "TravelCosts",
    "make_plan",
    "parse_task",
    "score",
]
