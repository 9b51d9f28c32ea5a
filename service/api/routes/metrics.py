"""GET /metrics: the Prometheus scrape (when CECI_METRICS is on; see `service.api.metrics`)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from service.api.metrics import Metrics

router = APIRouter(tags=["meta"])


@router.get("/metrics", include_in_schema=False)
async def metrics(request: Request) -> Response:
    """Prometheus text format (or OpenMetrics, when the scraper's `Accept` asks for it)."""
    registry: Metrics = request.app.state.metrics
    body, content_type = registry.exposition(request.headers.get("accept"))
    return Response(body, media_type=content_type)
