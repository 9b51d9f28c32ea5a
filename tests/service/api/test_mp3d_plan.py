"""The Matterport3D example house end to end through POST /plan: one task of each category.

Skipped when the house (../shared/data or $CECI_DATA_DIR) or spark_dsg is absent.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from fastapi.testclient import TestClient

from model.graph.scene_graph import Layer, SceneGraph
from model.interop.mp3d import load_mp3d_house
from model.interop.spark_dsg_export import to_spark_dsg
from model.interop.spark_dsg_io import dump_spark_dsg_json
from model.paths import data_dir, mp3d_example_house
from model.taxonomy.taxonomy import load_taxonomy

try:
    import spark_dsg.mp3d as _mp3d
except ImportError:  # the optional extra is absent
    _mp3d = None

pytestmark = pytest.mark.skipif(_mp3d is None, reason="spark_dsg (ceci-planner[hydra]) missing")

TASKS = {
    "chair": "fetch a chair to drag",
    "fabric": "bring me something to dry the wet floor",
    "container_solids": "I need a container to throw away garbage",
    "container_liquids": "get a cup for hot tea",
}


@pytest.fixture(scope="module")
def house() -> SceneGraph:
    root = data_dir()
    path = mp3d_example_house(root) if root is not None else None
    if path is None or not path.is_file():
        pytest.skip("Matterport3D example house not available (set CECI_DATA_DIR)")
    return load_mp3d_house(path)


def start_room(house: SceneGraph) -> str:
    """The house's entryway, by its Matterport region label."""
    (room,) = [
        r.id
        for r in house.nodes_in(Layer.ROOM)
        if r.metadata.get("mp3d_region_label") == "entryway"
    ]
    return room


def post_plan(client: TestClient, graph: dict[str, Any], task: str, start: str) -> dict[str, Any]:
    resp = client.post("/plan", json={"graph": graph, "task": task, "start": {"node": start}})
    assert resp.status_code == 200, resp.text
    body: dict[str, Any] = resp.json()
    return body


@pytest.mark.parametrize("category", list(TASKS))
def test_house_plan_targets_objects_of_the_task_category_in_their_rooms(
    client: TestClient, house: SceneGraph, category: str
) -> None:
    plan = post_plan(client, house.to_dict(), TASKS[category], start_room(house))
    classes = load_taxonomy().categories[category].classes
    rooms = {r.id for r in house.nodes_in(Layer.ROOM)}
    assert plan["task"]["category"] == category
    assert plan["targets"], plan
    for target in plan["targets"]:
        node = house.node(target["id"])
        assert node.layer is Layer.OBJECT and node.label in classes
        assert target["room"] in rooms and target["room"] == house.room_of(target["id"])
        assert 0.0 <= target["probability"] <= 1.0 and math.isfinite(target["travel_cost"])
    scores = [t["score"] for t in plan["targets"]]
    assert scores == sorted(scores, reverse=True)
    candidate_rooms = {house.room_of(a["id"]) for a in plan["affordances"]}
    assert plan["room_order"]
    # Rooms with an observed candidate are those of the candidates; the others are expected
    # to hold unseen ones (include_unobserved) and say so.
    for visit in plan["room_order"]:
        assert (visit["observed_candidates"] > 0) == (visit["room"] in candidate_rooms)
    assert math.isfinite(plan["expected_cost"]) and plan["expected_cost"] >= 0.0
    assert 0.0 < plan["success_probability"] <= 1.0
    assert plan["unreachable"] == []  # the house's rooms are all connected by `adjacent` edges


def test_house_as_a_spark_dsg_document_gives_the_same_plan(
    client: TestClient, house: SceneGraph
) -> None:
    dsg, _ = to_spark_dsg(house)
    document = dump_spark_dsg_json(dsg, include_mesh=False)
    start = start_room(house)
    ours = post_plan(client, house.to_dict(), TASKS["container_solids"], start)
    hydra = post_plan(client, document, TASKS["container_solids"], start)
    assert [t["id"] for t in hydra["targets"]] == [t["id"] for t in ours["targets"]]
    assert [v["room"] for v in hydra["room_order"]] == [v["room"] for v in ours["room_order"]]
    assert math.isclose(hydra["expected_cost"], ours["expected_cost"], rel_tol=1e-6)
