"""POST /affordance: per-object affordance distributions for a scene graph."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response
from starlette.concurrency import run_in_threadpool

from service.api import errors
from service.api.config import Settings
from service.api.deps import PredictorDep, SettingsDep
from service.api.input_limits import InputLimits, graph_problems
from service.api.json_body import StrictJsonRoute
from service.api.json_response import json_response
from service.api.routes.responses import GRAPH_ERRORS
from service.api.schemas import AffordanceRequest, AffordanceResponse
from service.pipeline import affordance_body, parse_graph

router = APIRouter(tags=["estimation"], route_class=StrictJsonRoute)


def input_limits(settings: Settings) -> InputLimits:
    """The value limits the settings configure."""
    return InputLimits(settings.max_name_chars, settings.max_coordinate_m)


@router.post(
    "/affordance",
    operation_id="postAffordance",
    summary="Estimate per-object affordances",
    response_model=AffordanceResponse,
    responses=GRAPH_ERRORS,
)
async def post_affordance(
    body: AffordanceRequest, predictor: PredictorDep, settings: SettingsDep
) -> Response:
    """Affordance distributions of every object whose class has a category, in input order."""
    limits = input_limits(settings)

    def job() -> dict[str, Any]:
        graph = parse_graph(body.graph, settings.max_nodes)
        problems = graph_problems(graph, limits)
        if problems:
            raise errors.invalid_body(problems)
        return affordance_body(graph, predictor)

    return json_response(await run_in_threadpool(job))
