"""`use_labels`, `source` and `explain` on POST /affordance and POST /plan."""

from __future__ import annotations

import importlib.util
from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient

from model.graph.scene_graph import SceneGraph
from service.api.app import create_app
from service.pipeline import (
    merge_warnings,
    model_info,
    node_affordances,
    room_list,
)
from tests.service.support import make_settings

PLAN = {"task": "fetch a chair to drag", "start": {"node": "corridor"}}


def test_labels_are_read_by_default_and_each_node_says_its_source(
    client: TestClient, graph: dict[str, Any]
) -> None:
    body = client.post("/affordance", json={"graph": graph}).json()
    sources = {n["id"]: n["source"] for n in body["nodes"]}
    assert sources["chair_1"] == "label"  # raw_label "office chair"
    assert sources["stool_1"] == "label+context"  # "bar stool": carried or stepped
    assert set(sources.values()) <= {"label", "context", "label+context"}
    assert all("explanation" not in n for n in body["nodes"])


def test_use_labels_false_is_the_context_only_response_byte_for_byte(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": graph, "use_labels": False})
    predictor = client.app.state.predictor  # type: ignore[attr-defined]
    g = SceneGraph.from_dict(graph)
    prediction = predictor.predict(g)  # the paper's context-only path
    expected = {
        "nodes": node_affordances(g, prediction),
        "rooms": room_list(g, prediction.rooms),
        "model": model_info(predictor.info),
        "warnings": merge_warnings(prediction.warnings),
    }
    assert resp.content == orjson.dumps(expected)
    assert b'"source"' not in resp.content


def test_explain_lists_reasons_per_node(client: TestClient, graph: dict[str, Any]) -> None:
    body = client.post(
        "/affordance", json={"graph": graph, "explain": True, "use_labels": False}
    ).json()
    chair = next(n for n in body["nodes"] if n["id"] == "chair_1")
    expl = chair["explanation"]
    assert 1 <= len(expl["reasons"]) <= 5 and expl["context_nodes"] > 5
    # Reasons are ranked by size; the office desk raised chair_1's chance of being dragged.
    sizes = [sum(abs(v) for v in r["effect"].values()) for r in expl["reasons"]]
    assert sizes == sorted(sizes, reverse=True)
    desk = next(r for r in expl["reasons"] if r["node"] == "desk_1")
    assert desk["effect"]["dragged"] > 0 and desk["same"] == 1
    assert "label_effect" not in expl and "source" not in chair


def test_plan_ranks_reasons_by_the_task_affordance(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post("/plan", json={"graph": graph, **PLAN, "explain": True})
    assert resp.status_code == 200, resp.text
    body = resp.json()
    for node in body["affordances"]:
        assert node["source"] in {"label", "label+context", "context"}
        steps = [abs(r["effect"]["dragged"]) for r in node["explanation"]["reasons"]]
        assert steps == sorted(steps, reverse=True)
        assert "label_effect" in node["explanation"]  # every chair here has an annotated label


def test_plan_with_labels_off_is_unchanged(client: TestClient, graph: dict[str, Any]) -> None:
    off = client.post("/plan", json={"graph": graph, **PLAN, "use_labels": False}).json()
    assert all("source" not in n for n in off["affordances"])
    on = client.post("/plan", json={"graph": graph, **PLAN}).json()
    p_off = {t["id"]: t["probability"] for t in off["targets"]}
    p_on = {t["id"]: t["probability"] for t in on["targets"]}
    assert p_on["chair_3"] > p_off["chair_3"]  # a "conference chair": dragged


def test_explaining_a_graph_over_the_bound_is_a_422_naming_the_setting(
    graph: dict[str, Any],
) -> None:
    with TestClient(create_app(make_settings(explain_max_nodes=10))) as c:
        resp = c.post("/affordance", json={"graph": graph, "explain": True})
        assert resp.status_code == 422
        item = resp.json()["detail"][0]
        assert item["loc"] == ["body", "graph"] and item["type"] == "explain_too_large"
        assert "CECI_EXPLAIN_MAX_NODES" in item["msg"]
        assert c.post("/affordance", json={"graph": graph}).status_code == 200


@pytest.mark.parametrize("field", ["use_labels", "explain"])
def test_the_options_must_be_booleans(
    client: TestClient, graph: dict[str, Any], field: str
) -> None:
    resp = client.post("/affordance", json={"graph": graph, field: "sometimes"})
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["loc"] == ["body", field]


@pytest.mark.skipif(importlib.util.find_spec("wordllama") is None, reason="no wordllama")
def test_an_open_vocabulary_label_is_resolved_and_warned(
    client: TestClient, graph: dict[str, Any]
) -> None:
    graph["nodes"].append({"id": "bin_x", "layer": "object", "label": "white plastic bin"})
    graph["edges"].append({"source": "office", "target": "bin_x"})
    body = client.post("/affordance", json={"graph": graph}).json()
    node = next(n for n in body["nodes"] if n["id"] == "bin_x")
    assert node["category"] == "container_solids" and node["label"] == "white plastic bin"
    assert any("'white plastic bin' → container_solids" in w for w in body["warnings"])
    off = client.post("/affordance", json={"graph": graph, "use_labels": False}).json()
    assert all(n["id"] != "bin_x" for n in off["nodes"])
