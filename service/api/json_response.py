"""Route results encoded once with orjson, not validated again against `response_model`."""

from __future__ import annotations

from typing import Any

import orjson
from fastapi import Response


def json_response(content: Any) -> Response:
    """A JSON response; identical content gives identical bytes."""
    return Response(content=orjson.dumps(content), media_type="application/json")
