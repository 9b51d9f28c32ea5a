"""The graph body path: valid bodies take the one-pass decoder, and both paths agree."""

from __future__ import annotations

import json
from typing import Any

import pytest

from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from service.api.json_body import _fast, _full, parse_graph_body
from service.api.schemas.requests import AffordanceRequest, GraphRequest, PlanRequest

LIMITS = GraphLimits(max_nodes=1_000)
PLAN = {
    "task": {"category": "chair", "affordance": "dragged"},
    "start": {"position": [0.0, 1.0, 0.0]},
    "options": {"max_targets": 3, "visited": ["kitchen"]},
    "graph_format": "scene_graph",
}


@pytest.mark.parametrize(("model", "extra"), [(AffordanceRequest, {}), (PlanRequest, PLAN)])
def test_valid_bodies_take_the_one_pass_path_and_agree_with_the_full_one(
    graph: dict[str, Any], model: type[GraphRequest], extra: dict[str, Any]
) -> None:
    raw = json.dumps({"graph": graph, **extra}).encode()
    fast, full = _fast(raw, model, LIMITS), _full(raw, model, LIMITS)
    assert fast is not None and isinstance(fast.graph, SceneGraph)
    assert isinstance(full.graph, SceneGraph)
    assert fast.graph.to_dict() == full.graph.to_dict() == SceneGraph.from_dict(graph).to_dict()
    assert fast.model_dump(exclude={"graph"}) == full.model_dump(exclude={"graph"})
    assert parse_graph_body(raw, model, LIMITS).model_dump(exclude={"graph"}) == (
        fast.model_dump(exclude={"graph"})
    )


@pytest.mark.parametrize(
    "body",
    [
        b'{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "r"}]}, "colour": 1}',
        b'{"graph": {"nodes": [{"id": "r", "layer": "room", "label": " "}]}}',
        b'{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "r"}], "layer_ids": []}}',
        b'{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "r", "position": [1e400, 0, 0]}]}}',
    ],
    ids=["unknown-field", "blank-label", "spark-marker", "overflow"],
)
def test_anything_doubtful_leaves_the_one_pass_path(body: bytes) -> None:
    assert _fast(body, AffordanceRequest, LIMITS) is None
