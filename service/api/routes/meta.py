"""GET (and HEAD) /healthz and /readyz, and GET /taxonomy."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from service.api.deps import PredictorDep
from service.api.json_body import StrictJsonRoute
from service.api.routes.responses import META_ERRORS
from service.api.schemas.responses import HealthResponse, ReadyResponse, TaxonomyResponse
from service.pipeline import model_info

router = APIRouter(tags=["meta"], route_class=StrictJsonRoute)


@router.get(
    "/healthz", operation_id="getHealthz", summary="Liveness", response_model=HealthResponse
)
async def healthz() -> dict[str, str]:
    """The process is alive (it answers even while the model loads, under load, and without the
    bearer token)."""
    return {"status": "ok"}


# HEAD answers like GET, without the body (uvicorn drops it): for probes that only look at
# the status. Left out of the OpenAPI document (one operation per route).
router.add_api_route("/healthz", healthz, methods=["HEAD"], include_in_schema=False)


@router.get(
    "/readyz",
    operation_id="getReadyz",
    summary="Readiness: the model is loaded",
    response_model=ReadyResponse,
    responses=META_ERRORS,
)
async def readyz(request: Request, predictor: PredictorDep) -> dict[str, Any]:
    """The model is loaded and serving; 503 before that. `open_vocabulary` says whether labels
    outside the raw mapping are matched (the service serves either way)."""
    reason = getattr(request.app.state, "open_vocabulary_error", None)
    vocab = {"available": reason is None, "reason": reason}
    return {"status": "ready", "model": model_info(predictor.info), "open_vocabulary": vocab}


router.add_api_route("/readyz", readyz, methods=["HEAD"], include_in_schema=False)


@router.get(
    "/taxonomy",
    operation_id="getTaxonomy",
    summary="Supported classes, categories, affordances and task phrases",
    response_model=TaxonomyResponse,
    responses=META_ERRORS,
)
async def taxonomy(predictor: PredictorDep) -> dict[str, Any]:
    """The object classes and, per affordance category, its affordances and example phrases."""
    tax = predictor.taxonomy
    return {
        "classes": list(tax.classes),
        "categories": {
            name: {
                "affordances": list(cat.affordances),
                "phrases": {aff: list(cat.phrases.get(aff, ())) for aff in cat.affordances},
            }
            for name, cat in tax.categories.items()
        },
    }
