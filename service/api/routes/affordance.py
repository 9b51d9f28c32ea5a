"""POST /affordance: per-object affordance distributions for a scene graph."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response

from model.graph.types import GraphLimits
from model.work_budget import check as check_budget
from service.api.compute import mark_work, run_job
from service.api.deps import PredictorDep, SettingsDep
from service.api.json_body import StrictJsonRoute
from service.api.json_response import json_response
from service.api.metrics import record_graph_nodes
from service.api.middleware.timeouts import work_budget
from service.api.routes.responses import GRAPH_ERRORS
from service.api.schemas.requests import AffordanceRequest, model_observations
from service.api.schemas.responses import AffordanceResponse
from service.pipeline import affordance_body, parse_graph

router = APIRouter(tags=["estimation"], route_class=StrictJsonRoute)


@router.post(
    "/affordance",
    operation_id="postAffordance",
    summary="Estimate per-object affordances",
    response_model=AffordanceResponse,
    responses=GRAPH_ERRORS,
)
async def post_affordance(
    request: Request, body: AffordanceRequest, predictor: PredictorDep, settings: SettingsDep
) -> Response:
    """Each object's affordance distribution and success probabilities (objects whose class has
    a category, in input order) and each room's probability of holding a suitable object."""
    limits = GraphLimits.from_settings(settings)
    budget = work_budget(request)  # stops the work on a 504 or at shutdown

    def job() -> dict[str, Any]:
        check_budget(budget)
        graph = parse_graph(body.graph, limits, body.labelspace, settings.label_spaces)
        check_budget(budget)
        record_graph_nodes(request, len(graph.nodes))
        return affordance_body(
            graph,
            predictor,
            body.use_labels,
            body.explain,
            budget,
            model_observations(body.observations),
        )

    mark_work(request, body, predictor)
    return json_response(await run_job(request, job))
