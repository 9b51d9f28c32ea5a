"""POST /affordance: the happy path on the example graph and every documented error."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.graph.scene_graph import Layer
from model.nn.checkpoint import file_sha256
from tests.service.support import CHECKPOINT


def test_affordance_lists_categorised_objects_in_input_order(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 200, resp.text
    body = resp.json()
    tax = client.app.state.predictor.taxonomy  # type: ignore[attr-defined]
    expected = [
        n["id"]
        for n in graph["nodes"]
        if n["layer"] == Layer.OBJECT.value and tax.category_of(n["label"]) is not None
    ]
    assert [n["id"] for n in body["nodes"]] == expected
    labels = {n["id"]: n["label"] for n in graph["nodes"]}
    for node in body["nodes"]:
        cat = tax.categories[node["category"]]
        assert node["label"] == labels[node["id"]]
        assert cat.name == tax.category_of(node["label"]).name
        assert list(node["affordances"]) == list(cat.affordances)
        assert math.isclose(sum(node["affordances"].values()), 1.0, abs_tol=1e-6)
        assert all(0.0 <= p <= 1.0 for p in node["affordances"].values())
        assert list(node["success"]) == list(cat.affordances)
        assert all(0.0 <= p <= 1.0 for p in node["success"].values())


def test_affordance_gives_every_room_its_expectation(
    client: TestClient, graph: dict[str, Any]
) -> None:
    body = client.post("/affordance", json={"graph": graph}).json()
    tax = client.app.state.predictor.taxonomy  # type: ignore[attr-defined]
    rooms = [n["id"] for n in graph["nodes"] if n["layer"] == Layer.ROOM.value]
    assert [r["id"] for r in body["rooms"]] == rooms
    for room in body["rooms"]:
        assert list(room["success"]) == list(tax.categories)
        for name, cat in tax.categories.items():
            assert list(room["success"][name]) == list(cat.affordances)
            assert all(0.0 <= p <= 1.0 for p in room["success"][name].values())
    # A room's chance of holding a suitable object is at least that of each object in it.
    room_of = {e["target"]: e["source"] for e in graph["edges"]}
    by_room = {r["id"]: r["success"] for r in body["rooms"]}
    for node in body["nodes"]:
        room = by_room[room_of[node["id"]]][node["category"]]
        for a, p in node["success"].items():
            assert room[a] >= p - 0.05


def test_affordance_reports_the_model_that_answered(
    client: TestClient, graph: dict[str, Any]
) -> None:
    body = client.post("/affordance", json={"graph": graph}).json()
    info = client.app.state.predictor.info  # type: ignore[attr-defined]
    assert body["model"] == {"name": info.name, "version": info.version, "sha256": info.sha256}
    assert body["model"]["sha256"] == file_sha256(CHECKPOINT)


def test_affordance_warns_about_unknown_labels(client: TestClient, graph: dict[str, Any]) -> None:
    graph["nodes"].append(
        {"id": "gizmo_1", "layer": "object", "label": "flux capacitor", "position": [0, 1, 0]}
    )
    graph["edges"].append({"source": "corridor", "target": "gizmo_1"})
    body = client.post("/affordance", json={"graph": graph}).json()
    assert any("gizmo_1" in w for w in body["warnings"])
    assert "gizmo_1" not in [n["id"] for n in body["nodes"]]


def _break_layer(g: dict[str, Any]) -> None:
    g["nodes"][5]["layer"] = "shelf"


def _dangling_edge(g: dict[str, Any]) -> None:
    g["edges"].append({"source": "kitchen", "target": "mug_9"})


def _duplicate_id(g: dict[str, Any]) -> None:
    g["nodes"].append({"id": "chair_1", "layer": "object", "label": "chair"})


def _nan_position(g: dict[str, Any]) -> None:
    g["nodes"][6]["position"] = [1.0, 2.0]


def _object_contains_room(g: dict[str, Any]) -> None:
    g["edges"].append({"source": "desk_1", "target": "kitchen"})


@pytest.mark.parametrize(
    ("breaks", "loc", "needle"),
    [
        (_break_layer, ["body", "graph", "nodes", "printer_1", "layer"], "shelf"),
        (_dangling_edge, ["body", "graph", "edges", 30], "mug_9"),
        (_duplicate_id, ["body", "graph", "nodes", 27, "id"], "chair_1"),
        (_nan_position, ["body", "graph", "nodes", "plant_1", "position"], "3 numbers"),
        (_object_contains_room, ["body", "graph", "edges", 30], "kitchen"),
    ],
)
def test_invalid_graph_is_422_naming_node_or_edge(
    client: TestClient, graph: dict[str, Any], breaks: Any, loc: list[Any], needle: str
) -> None:
    breaks(graph)
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert any(d["loc"] == loc and needle in d["msg"] for d in detail), detail
    assert all(d["type"] == "graph_invalid" for d in detail)


def test_every_graph_problem_is_reported_at_once(client: TestClient, graph: dict[str, Any]) -> None:
    _break_layer(graph)
    graph["nodes"][6]["label"] = ""
    graph["edges"][0]["relation"] = "inside"
    detail = client.post("/affordance", json={"graph": graph}).json()["detail"]
    assert sorted(tuple(map(str, d["loc"][2:])) for d in detail) == [
        ("edges", "0", "relation"),
        ("nodes", "plant_1", "label"),
        ("nodes", "printer_1", "layer"),
    ]


@pytest.mark.parametrize(
    ("body", "loc", "needle"),
    [
        ({}, ["body", "graph"], "required"),
        ({"graph": [1, 2]}, ["body", "graph"], "dictionary"),
        ({"graph": {"nodes": []}, "format": "spark_dsg"}, ["body", "format"], "Extra"),
        ({"graph": {"nodes": []}}, ["body", "graph", "nodes"], "empty"),
        ({"graph": {"nodes": "b"}}, ["body", "graph", "nodes"], "must be a list"),
    ],
)
def test_malformed_request_is_422_naming_the_field(
    client: TestClient, body: dict[str, Any], loc: list[Any], needle: str
) -> None:
    resp = client.post("/affordance", json=body)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert any(d["loc"] == loc and needle in d["msg"] for d in detail), detail
    assert all("input" not in d for d in detail)


@pytest.mark.parametrize("payload", [b'{"graph": {"nodes": [', b"not json", b'{"graph": NaN'])
def test_malformed_json_is_422_with_a_clear_message(client: TestClient, payload: bytes) -> None:
    resp = client.post("/affordance", content=payload, headers={"content-type": "application/json"})
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body"]
    assert item["msg"].startswith("malformed JSON:")
    assert item["type"] == "json_invalid"


def test_body_without_json_content_type_is_422_saying_so(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post(
        "/affordance",
        content=json.dumps({"graph": graph}),
        headers={"content-type": "application/x-www-form-urlencoded"},
    )
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["header", "content-type"]
    assert "application/json" in item["msg"] and "x-www-form-urlencoded" in item["msg"]


@pytest.mark.parametrize(
    ("method", "path", "status"), [("get", "/nope", 404), ("get", "/affordance", 405)]
)
def test_framework_errors_use_the_same_body(
    client: TestClient, method: str, path: str, status: int
) -> None:
    resp = client.request(method, path)
    assert resp.status_code == status
    assert resp.json()["detail"][0]["type"] == "http_error"


def test_non_utf8_body_is_422_malformed_json(client: TestClient) -> None:
    resp = client.post(
        "/affordance",
        content=b'{"graph": "\xff\xfe"}',
        headers={"content-type": "application/json"},
    )
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body"] and "not UTF-8" in item["msg"]
