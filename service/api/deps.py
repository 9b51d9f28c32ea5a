"""FastAPI dependencies (async: on the loop), the settings and predictor, and header checks."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from model.nn.predictor import Predictor
from service.api.config import Settings
from service.api.errors import bad_content_length, not_ready


async def get_settings(request: Request) -> Settings:
    """The settings the app was built with."""
    settings: Settings = request.app.state.settings
    return settings


async def get_predictor(request: Request) -> Predictor:
    """The predictor loaded in the lifespan; 503 before it is loaded."""
    predictor: Predictor | None = getattr(request.app.state, "predictor", None)
    if predictor is None:
        raise not_ready()
    return predictor


def check_content_length(request: Request) -> None:
    """400 for a Content-Length that is not a non-negative integer (not every server refuses it)."""
    declared = request.headers.get("content-length")
    if declared is not None and not declared.strip().isdigit():
        raise bad_content_length(declared.strip())


def is_json(request: Request) -> bool:
    """Whether the request's Content-Type is JSON (`application/json` or `application/*+json`)."""
    media = request.headers.get("content-type", "").split(";")[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


SettingsDep = Annotated[Settings, Depends(get_settings)]
PredictorDep = Annotated[Predictor, Depends(get_predictor)]
