"""POST /affordance: per-object affordance distributions for a scene graph."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from model.scene_graph import SceneGraphError
from service import errors
from service.deps import PredictorDep, SettingsDep
from service.pipeline import GraphTooLargeError, affordance_body, parse_graph
from service.schemas import AffordanceRequest, AffordanceResponse, ErrorResponse

router = APIRouter(tags=["estimation"])

GRAPH_ERRORS: dict[int | str, dict[str, Any]] = {
    413: {
        "model": ErrorResponse,
        "description": "Body over CECI_MAX_BODY_BYTES or graph over CECI_MAX_NODES.",
    },
    422: {
        "model": ErrorResponse,
        "description": "Invalid request: each item names the field, node id or edge.",
    },
    503: {"model": ErrorResponse, "description": "The model is not loaded yet."},
}


@router.post(
    "/affordance",
    operation_id="postAffordance",
    summary="Estimate per-object affordances",
    response_model=AffordanceResponse,
    responses=GRAPH_ERRORS,
)
async def post_affordance(
    body: AffordanceRequest, predictor: PredictorDep, settings: SettingsDep
) -> dict[str, Any]:
    """Affordance distributions of every object whose class has a category, in input order."""

    def job() -> dict[str, Any]:
        graph = parse_graph(body.graph, settings.max_nodes)
        return affordance_body(graph, predictor)

    try:
        return await run_in_threadpool(job)
    except GraphTooLargeError as exc:
        raise errors.graph_too_large(exc) from exc
    except SceneGraphError as exc:
        raise errors.invalid_graph(exc) from exc
