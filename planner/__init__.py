"""Task parsing, travel cost, target ranking and room visit order (no torch, no FastAPI)."""

from planner.errors import (
    AffordanceError,
    OptionsError,
    PlannerError,
    Problem,
    StartError,
    TaskParseError,
)
from planner.plan import Plan, PlanOptions, RoomVisit, Unreachable, make_plan
from planner.ranking import DEFAULT_COST_WEIGHT, Target, score
from planner.task import Task, parse_task, supported_tasks
from planner.travel_cost import CostMode, StartNode, StartPosition, TravelCosts
from planner.visit_order.exact import solve_exact
from planner.visit_order.heuristic import solve_heuristic
from planner.visit_order.problem import (
    Objective,
    SolveMethod,
    VisitProblem,
    expected_cost,
    expected_cost_if_found,
    order_cost,
)

__all__ = [
    "DEFAULT_COST_WEIGHT",
    "AffordanceError",
    "CostMode",
    "Objective",
    "OptionsError",
    "Plan",
    "PlanOptions",
    "PlannerError",
    "Problem",
    "RoomVisit",
    "SolveMethod",
    "StartError",
    "StartNode",
    "StartPosition",
    "Target",
    "Task",
    "TaskParseError",
    "TravelCosts",
    "Unreachable",
    "VisitProblem",
    "expected_cost",
    "expected_cost_if_found",
    "make_plan",
    "order_cost",
    "parse_task",
    "score",
    "solve_exact",
    "solve_heuristic",
    "supported_tasks",
]
