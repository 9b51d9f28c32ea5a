"""FastAPI dependencies: the settings and the loaded predictor, as `Annotated` aliases.

They are `async def` so that FastAPI calls them on the event loop: a plain `def` dependency
costs a worker-thread round trip per request.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request

from model.nn.predictor import Predictor
from service.api.config import Settings
from service.api.errors import not_ready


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


SettingsDep = Annotated[Settings, Depends(get_settings)]
PredictorDep = Annotated[Predictor, Depends(get_predictor)]
