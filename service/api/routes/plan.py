"""POST /plan: ranked targets and a room visit order for a task."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from model.graph.types import GraphLimits
from planner import PlanOptions, StartNode, StartPosition
from service.api.compute import run_job
from service.api.deps import PredictorDep, SettingsDep
from service.api.json_body import StrictJsonRoute
from service.api.json_response import json_response
from service.api.metrics import record_graph_nodes
from service.api.middleware.timeouts import work_budget
from service.api.routes.responses import GRAPH_ERRORS
from service.api.schemas.requests import PlanRequest
from service.api.schemas.responses import PlanResponse, TaskErrorResponse
from service.pipeline import parse_graph, plan_body

router = APIRouter(tags=["planning"], route_class=StrictJsonRoute)

PLAN_ERRORS: dict[int | str, dict[str, Any]] = {
    **GRAPH_ERRORS,
    422: {
        "model": TaskErrorResponse,
        "description": (
            "Invalid request. Items name the field, node id or edge. An unknown start node is "
            "422 at `body.start.node` (it is a field of the body, not a missing resource). A "
            "task that cannot be parsed is 422 at `body.task` and the body also carries "
            "`understood` and `supported`. Values over the input limits (NaN or Infinity, "
            "over-long or control-character ids and labels, coordinates beyond "
            "±CECI_MAX_COORDINATE_M, also at `body.start.position`) are 422 at their field."
        ),
    },
}


@router.post(
    "/plan",
    operation_id="postPlan",
    summary="Plan where to look for an object that affords a task",
    response_model=PlanResponse,
    response_model_exclude_unset=True,  # `task.text` is absent for a {category, affordance} task
    responses=PLAN_ERRORS,
)
async def post_plan(
    request: Request, body: PlanRequest, predictor: PredictorDep, settings: SettingsDep
) -> Response:
    """Rank the objects likely to afford the task and order the rooms to visit from the start."""
    task = body.task if isinstance(body.task, str) else body.task.model_dump()
    start: StartPosition | StartNode
    if body.start.position is not None:
        x, y, z = body.start.position
        start = StartPosition(position=(x, y, z))
    else:
        start = StartNode(node_id=str(body.start.node))
    opts = body.options
    limits = GraphLimits.from_settings(settings)
    budget = work_budget(request)  # stops the planner on a 504 or at shutdown

    def job() -> dict[str, Any]:
        options = PlanOptions(
            max_targets=opts.max_targets,
            min_probability=opts.min_probability,
            cost_weight=opts.cost_weight,
            visited=frozenset(opts.visited),
            excluded=frozenset(opts.excluded),
            include_unobserved=opts.include_unobserved,
            objective=opts.objective,
        )
        graph = parse_graph(body.graph, limits)  # checked already, unless in another format
        record_graph_nodes(request, len(graph.nodes))
        return plan_body(
            graph, predictor, task, start, options, body.use_labels, body.explain, budget
        )

    return json_response(await run_job(request, job))
