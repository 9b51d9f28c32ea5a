"""POST /plan: the happy paths on the example graph and every documented error."""

from __future__ import annotations

import math
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.graph.scene_graph import SceneGraph


def _graph(data: dict[str, Any]) -> SceneGraph:
    return SceneGraph.from_dict(data)


CHAIRS = ["chair_1", "chair_2", "stool_1", "chair_3", "chair_4", "chair_5"]


def plan(client: TestClient, graph: dict[str, Any], **fields: Any) -> Any:
    body = {"graph": graph, "task": "fetch a chair to drag", "start": {"node": "corridor"}}
    body.update(fields)
    return client.post("/plan", json=body)


def test_plan_from_free_text_ranks_chairs(client: TestClient, graph: dict[str, Any]) -> None:
    resp = plan(client, graph)
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["task"] == {
        "category": "chair",
        "affordance": "dragged",
        "text": "fetch a chair to drag",
    }
    ids = [t["id"] for t in body["targets"]]
    assert 1 <= len(ids) <= 5 and set(ids) <= set(CHAIRS)
    scores = [t["score"] for t in body["targets"]]
    assert scores == sorted(scores, reverse=True)
    observed = {r["room"] for r in body["room_order"] if r["observed_candidates"] > 0}
    assert observed == {"office", "kitchen", "meeting_room"}  # the rooms holding chairs
    arrivals = [r["arrival_cost"] for r in body["room_order"]]
    assert arrivals == sorted(arrivals)
    assert 0.0 < body["success_probability"] <= 1.0
    assert math.isfinite(body["expected_cost"])
    assert body["unreachable"] == []


def test_plan_carries_the_candidates_affordances(client: TestClient, graph: dict[str, Any]) -> None:
    body = plan(client, graph).json()
    assert [n["id"] for n in body["affordances"]] == CHAIRS
    by_id = {n["id"]: n["success"]["dragged"] for n in body["affordances"]}
    for t in body["targets"]:
        assert t["probability"] == pytest.approx(by_id[t["id"]])
    direct = client.post("/affordance", json={"graph": graph}).json()["nodes"]
    assert {n["id"]: n for n in direct if n["category"] == "chair"} == {
        n["id"]: n for n in body["affordances"]
    }


def test_plan_from_task_spec_and_position(client: TestClient, graph: dict[str, Any]) -> None:
    resp = plan(
        client,
        graph,
        task={"category": "container_liquids", "affordance": "hot_liquids"},
        start={"position": [6.5, 4.5, 0.0]},
        options={"max_targets": 2, "excluded": ["mug_1"]},
    )
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert body["task"] == {"category": "container_liquids", "affordance": "hot_liquids"}
    assert len(body["targets"]) <= 2
    assert "mug_1" not in [t["id"] for t in body["targets"]]
    assert [n["id"] for n in body["affordances"]] == ["mug_1", "mug_2", "bottle_1"]


def test_visited_rooms_are_left_out(client: TestClient, graph: dict[str, Any]) -> None:
    body = plan(client, graph, options={"visited": ["office", "meeting_room"]}).json()
    order = body["room_order"]
    assert not {"office", "meeting_room"} & {r["room"] for r in order}
    assert [r["room"] for r in order if r["observed_candidates"]] == ["kitchen"]
    assert [t["id"] for t in body["targets"]] == ["stool_1"]


def test_unparseable_task_is_422_with_the_supported_tasks(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = plan(client, graph, task="juggle the printer")
    assert resp.status_code == 422
    body = resp.json()
    (item,) = body["detail"]
    assert item["loc"] == ["body", "task"] and item["type"] == "task_not_understood"
    assert set(body["supported"]) == {"chair", "fabric", "container_solids", "container_liquids"}
    assert "dragged" in body["supported"]["chair"]
    assert isinstance(body["understood"], dict)


def test_unknown_task_spec_is_422_naming_it(client: TestClient, graph: dict[str, Any]) -> None:
    resp = plan(client, graph, task={"category": "chair", "affordance": "thrown"})
    assert resp.status_code == 422
    body = resp.json()
    assert body["detail"][0]["loc"] == ["body", "task"]
    assert "thrown" in body["detail"][0]["msg"]
    assert body["supported"]["chair"]


@pytest.mark.parametrize(
    ("start", "loc", "needle"),
    [
        ({"node": "lobby"}, ["body", "start", "node"], "lobby"),
        ({"node": "chair_1"}, ["body", "start", "node"], "chair_1"),
        ({"position": [1.0, 2.0]}, ["body", "start", "position"], "at least 3 items"),
        ({"position": [1.0, "a", 0]}, ["body", "start", "position", 1], "number"),
        ({"room": "corridor"}, ["body", "start", "room"], "Extra"),
        ({}, ["body", "start"], "exactly one of 'node'"),
        ({"node": "corridor", "position": [0, 0, 0]}, ["body", "start"], "exactly one of"),
    ],
)
def test_bad_start_is_422_naming_it(
    client: TestClient, graph: dict[str, Any], start: dict[str, Any], loc: list[Any], needle: str
) -> None:
    resp = plan(client, graph, start=start)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert any(d["loc"] == loc and needle in d["msg"] for d in detail), detail


def test_unreachable_start_is_422(client: TestClient, graph: dict[str, Any]) -> None:
    graph["nodes"].append(
        {"id": "annex", "layer": "room", "label": "annex", "position": [40, 0, 0]}
    )
    graph["edges"].append({"source": "floor_3", "target": "annex"})
    resp = plan(client, graph, start={"node": "annex"})
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body", "start", "node"] and "annex" in item["msg"]


@pytest.mark.parametrize(
    ("options", "loc", "needle"),
    [
        ({"max_targets": 0}, ["body", "options", "max_targets"], "greater than or equal to 1"),
        ({"min_probability": 1.5}, ["body", "options", "min_probability"], "less than"),
        ({"cost_weight": -1}, ["body", "options", "cost_weight"], "greater than"),
        ({"visited": ["attic"]}, ["body", "options", "visited", "attic"], "not in the graph"),
        ({"visited": ["chair_1"]}, ["body", "options", "visited", "chair_1"], "room ids"),
        ({"excluded": ["ghost"]}, ["body", "options", "excluded", "ghost"], "not in the graph"),
        ({"speed": 2}, ["body", "options", "speed"], "Extra"),
    ],
)
def test_bad_options_are_422_naming_the_field(
    client: TestClient, graph: dict[str, Any], options: dict[str, Any], loc: list[Any], needle: str
) -> None:
    resp = plan(client, graph, options=options)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert any(d["loc"] == loc and needle in d["msg"] for d in detail), detail


def test_invalid_graph_in_plan_is_422_naming_the_node(
    client: TestClient, graph: dict[str, Any]
) -> None:
    graph["edges"].append({"source": "kitchen", "target": "chair_1"})
    resp = plan(client, graph)
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body", "graph", "edges", 30]
    assert "chair_1" in item["msg"] and "two parents" in item["msg"]


@pytest.mark.parametrize("task", ["", {"category": "chair"}, 7])
def test_malformed_task_is_422(client: TestClient, graph: dict[str, Any], task: Any) -> None:
    resp = plan(client, graph, task=task)
    assert resp.status_code == 422
    assert all(d["loc"][:2] == ["body", "task"] for d in resp.json()["detail"])


def test_room_order_uses_the_room_level_expectation(
    client: TestClient, graph: dict[str, Any]
) -> None:
    body = plan(client, graph).json()
    assert body["room_probabilities"] == "model"  # the shipped v2 has a room head
    rooms = client.post("/affordance", json={"graph": graph}).json()["rooms"]
    expected = {r["id"]: r["success"]["chair"]["dragged"] for r in rooms}
    for visit in body["room_order"]:
        assert visit["probability"] == pytest.approx(expected[visit["room"]])
    in_room: dict[str, int] = {}
    for e in graph["edges"]:
        if e["target"] in CHAIRS:
            in_room[e["source"]] = in_room.get(e["source"], 0) + 1
    assert {v["room"]: v["observed_candidates"] for v in body["room_order"]} == {
        v["room"]: in_room.get(v["room"], 0) for v in body["room_order"]
    }
    left = 1.0
    for v in body["room_order"]:
        left *= 1.0 - v["probability"]
    assert body["success_probability"] == pytest.approx(1.0 - left)


def test_include_unobserved_option(client: TestClient, graph: dict[str, Any]) -> None:
    body = plan(client, graph, options={"include_unobserved": False}).json()
    assert body["room_order"] and all(v["observed_candidates"] > 0 for v in body["room_order"])
    resp = plan(client, graph, options={"include_unobserved": "yes"})
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["loc"] == ["body", "options", "include_unobserved"]


def test_objective_option(client: TestClient, graph: dict[str, Any]) -> None:
    found = plan(client, graph).json()
    assert found["objective"] == "if_found"
    assert 0 <= found["expected_cost_if_found"] <= found["expected_cost"] + 1e-9
    plain = plan(client, graph, options={"objective": "expected"}).json()
    assert plain["objective"] == "expected"
    assert plain["expected_cost"] <= found["expected_cost"] + 1e-9  # E is what it minimizes
    assert found["expected_cost_if_found"] <= plain["expected_cost_if_found"] + 1e-9
    resp = plan(client, graph, options={"objective": "fastest"})
    assert resp.status_code == 422
    item = resp.json()["detail"][0]
    assert item["loc"] == ["body", "options", "objective"]
    assert "if_found" in item["msg"] and "expected" in item["msg"]


def test_excluded_objects_condition_their_room(client: TestClient, graph: dict[str, Any]) -> None:
    full = plan(client, graph).json()
    tried = plan(client, graph, options={"excluded": ["chair_1"]}).json()
    before = {v["room"]: v for v in full["room_order"]}
    after = {v["room"]: v for v in tried["room_order"]}
    room = next(e["source"] for e in graph["edges"] if e["target"] == "chair_1")
    assert after.get(room, {"probability": 0.0})["probability"] <= before[room]["probability"]
    if room in after:
        assert after[room]["observed_candidates"] == before[room]["observed_candidates"] - 1


def test_a_model_without_room_estimates_plans_by_the_independence_product(
    graph: dict[str, Any],
) -> None:
    from model.paths import V1_CHECKPOINT
    from service.api.app import create_app
    from tests.service.support import make_settings

    with TestClient(create_app(make_settings(model_path=V1_CHECKPOINT))) as v1:
        body = plan(v1, graph).json()
    assert body["room_probabilities"] == "independence_product"
    assert any("independence product" in w for w in body["warnings"])
    assert all(visit["observed_candidates"] > 0 for visit in body["room_order"])
