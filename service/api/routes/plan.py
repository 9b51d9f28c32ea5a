"""POST /plan: ranked targets and a room visit order for a task."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from model.graph.types import GraphLimits
from model.work_budget import check as check_budget
from planner import PlanOptions, StartNode, StartPosition
from service.api.compute import mark_work, run_job
from service.api.deps import PredictorDep, SettingsDep
from service.api.json_body import StrictJsonRoute
from service.api.json_response import json_response
from service.api.metrics import record_graph_nodes
from service.api.middleware.timeouts import work_budget
from service.api.routes.responses import GRAPH_ERRORS
from service.api.schemas.requests import PlanRequest, model_observations
from service.api.schemas.responses import PlanResponse, TaskErrorResponse
from service.pipeline import parse_graph, plan_body

router = APIRouter(tags=["planning"], route_class=StrictJsonRoute)

PLAN_ERRORS: dict[int | str, dict[str, Any]] = {
    **GRAPH_ERRORS,
    422: {
        "model": TaskErrorResponse,
        "description": "Invalid request: items name the field, node id or edge (an unknown start "
        "node is at `body.start.node`; an unparsed task at `body.task`, with `understood` and "
        "`supported`).",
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
        fields = opts.model_dump() | {"visited": frozenset(opts.visited)}
        options = PlanOptions(**fields | {"excluded": frozenset(opts.excluded)})
        check_budget(budget)
        graph = parse_graph(body.graph, limits, body.labelspace, settings.label_spaces)
        check_budget(budget)
        record_graph_nodes(request, len(graph.nodes))
        return plan_body(
            graph,
            predictor,
            task,
            start,
            options,
            body.use_labels,
            body.explain,
            budget,
            model_observations(body.observations),
        )

    mark_work(request, body, predictor)
    return json_response(await run_job(request, job))
