"""The committed openapi/openapi.json matches the app; operation ids and errors are documented."""

from __future__ import annotations

from typing import Any

import pytest

from service.api.app import create_app
from service.api.openapi_export import openapi_document, render
from tests.service.support import REPO_ROOT, make_settings

COMMITTED = REPO_ROOT / "openapi" / "openapi.json"


@pytest.fixture(scope="module")
def document() -> dict[str, Any]:
    return openapi_document(create_app(make_settings()))


def test_committed_openapi_matches_the_app(document: dict[str, Any]) -> None:
    assert COMMITTED.read_text(encoding="utf-8") == render(document), (
        "openapi/openapi.json is stale: run `make openapi`"
    )


@pytest.mark.parametrize(
    ("path", "method", "operation_id"),
    [
        ("/affordance", "post", "postAffordance"),
        ("/plan", "post", "postPlan"),
        ("/healthz", "get", "getHealthz"),
        ("/readyz", "get", "getReadyz"),
        ("/taxonomy", "get", "getTaxonomy"),
    ],
)
def test_operation_ids_are_stable(
    document: dict[str, Any], path: str, method: str, operation_id: str
) -> None:
    assert document["paths"][path][method]["operationId"] == operation_id


@pytest.mark.parametrize("path", ["/affordance", "/plan"])
def test_errors_are_documented(document: dict[str, Any], path: str) -> None:
    responses = document["paths"][path]["post"]["responses"]
    assert {"200", "413", "422"} <= set(responses)
    assert "HTTPValidationError" not in document["components"]["schemas"]


@pytest.mark.parametrize("schema", ["AffordanceRequest", "PlanRequest"])
def test_request_schemas_carry_the_example_graph(document: dict[str, Any], schema: str) -> None:
    examples = document["components"]["schemas"][schema]["examples"]
    assert examples and all(e["graph"]["nodes"][0]["id"] == "floor_3" for e in examples)


def test_render_is_deterministic(document: dict[str, Any]) -> None:
    text = render(document)
    assert text.endswith("}\n")
    assert text == render(openapi_document(create_app(make_settings(max_nodes=3))))
