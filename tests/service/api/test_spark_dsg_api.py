"""POST /affordance and /plan with a Spark-DSG (Hydra) document as `graph`: detection, the
`graph_format` field, NodeSymbol ids, converter warnings, malformed documents, the missing extra."""

from __future__ import annotations

import copy
import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.schemas import examples
from tests.service.support import make_settings

try:
    import spark_dsg as sd
except ImportError:  # the optional extra is absent: only the missing-extra tests run
    sd = None

requires_dsg = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")

# Object symbol → (name or None, semantic label or None, category the raw mapping gives it).
OBJECTS: dict[tuple[str, int], tuple[str | None, int | None, str]] = {
    ("O", 0): ("office chair", None, "chair"),
    ("O", 1): ("trash can", None, "container_solids"),
    ("O", 2): (None, 7, "container_liquids"),  # "mug" through the OBJECTS labelspace
    ("O", 3): ("towel", None, "fabric"),
    ("O", 4): ("chair", None, "chair"),
}
OBJECT_PLACE = {("O", 0): 0, ("O", 1): 0, ("O", 2): 1, ("O", 3): 2, ("O", 4): 2}
PLACE_ROOM = {0: 0, 1: 1, 2: 2}
TASKS = {
    "chair": "fetch a chair to drag",
    "fabric": "bring me something to dry the wet floor",
    "container_solids": "I need a container to throw away garbage",
    "container_liquids": "get a cup for hot tea",
}


def hydra_document(tmp_path: Path, with_agent: bool = False) -> dict[str, Any]:
    """Objects under places under rooms, room and place adjacency, positions, names and
    labelspaces, built with the spark_dsg API and saved to JSON; the parsed file is returned."""
    dsg = sd.DynamicSceneGraph()

    def add(layer: str, symbol: Any, attrs_cls: str, pos: list[float], **fields: Any) -> None:
        attrs = getattr(sd, attrs_cls)()
        attrs.position = pos
        for k, v in fields.items():
            setattr(attrs, k, v)
        assert dsg.add_node(layer, symbol, attrs)

    for r in PLACE_ROOM.values():
        add(
            "ROOMS",
            sd.NodeSymbol("R", r),
            "RoomNodeAttributes",
            [5.0 * r, 0.0, 1.5],
            semantic_label=r,
        )
    for p, r in PLACE_ROOM.items():
        add("PLACES", sd.NodeSymbol("p", p), "PlaceNodeAttributes", [5.0 * r + 0.5, 0.5, 0.0])
        assert dsg.insert_edge(sd.NodeSymbol("R", r), sd.NodeSymbol("p", p))
    for (cat, i), (name, semantic, _) in OBJECTS.items():
        fields: dict[str, Any] = {"name": name} if name else {"semantic_label": semantic}
        room = PLACE_ROOM[OBJECT_PLACE[(cat, i)]]
        add(
            "OBJECTS",
            sd.NodeSymbol(cat, i),
            "ObjectNodeAttributes",
            [5.0 * room + i * 0.3, 1.0, 0.5],
            **fields,
        )
        assert dsg.insert_edge(sd.NodeSymbol("p", OBJECT_PLACE[(cat, i)]), sd.NodeSymbol(cat, i))
    for a, b in [(0, 1), (1, 2)]:
        assert dsg.insert_edge(sd.NodeSymbol("R", a), sd.NodeSymbol("R", b))
        assert dsg.insert_edge(sd.NodeSymbol("p", a), sd.NodeSymbol("p", b))
    if with_agent:
        agent = sd.AgentNodeAttributes()
        agent.position = [0.0, 0.0, 0.0]
        assert dsg.add_node(2, sd.NodeSymbol("a", 0), agent, sd.PartitionId("a"))
    dsg.set_labelspace(sd.Labelspace({0: "office", 1: "kitchen", 2: "lounge"}), "ROOMS")
    dsg.set_labelspace(sd.Labelspace({7: "mug"}), "OBJECTS")
    path = tmp_path / "hydra.json"
    dsg.save(str(path), False)
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def symbols(doc: dict[str, Any], layer: int) -> set[str]:
    """The NodeSymbol strings of the document's nodes in one layer (partition 0)."""
    return {
        str(sd.NodeSymbol(n["id"]))
        for n in doc["nodes"]
        if n["layer"] == layer and n.get("partition", 0) == 0
    }


def category_of(symbol: str) -> str:
    return {str(sd.NodeSymbol(c, i)): cat for (c, i), (_, _, cat) in OBJECTS.items()}[symbol]


@pytest.fixture
def doc(tmp_path: Path) -> dict[str, Any]:
    return hydra_document(tmp_path)


# ----------------------------------------------------------------------------- /plan
@requires_dsg
@pytest.mark.parametrize("category", list(TASKS))
def test_plan_on_a_hydra_graph_targets_the_documents_objects_of_the_task_category(
    client: TestClient, doc: dict[str, Any], category: str
) -> None:
    resp = client.post(
        "/plan", json={"graph": doc, "task": TASKS[category], "start": {"node": "R(0)"}}
    )
    assert resp.status_code == 200, resp.text
    plan = resp.json()
    assert plan["task"]["category"] == category
    assert plan["targets"], plan
    objects, rooms = symbols(doc, 2), symbols(doc, 4)
    for target in plan["targets"]:
        assert target["id"] in objects and category_of(target["id"]) == category
        assert target["room"] in rooms
    assert [v["room"] for v in plan["room_order"]] and {
        v["room"] for v in plan["room_order"]
    } <= rooms
    assert math.isfinite(plan["expected_cost"]) and plan["expected_cost"] >= 0.0
    assert 0.0 < plan["success_probability"] <= 1.0
    assert {a["id"] for a in plan["affordances"]} == {
        s for s in objects if category_of(s) == category
    }


@requires_dsg
def test_plan_from_a_position_attaches_to_the_hydra_graph(
    client: TestClient, doc: dict[str, Any]
) -> None:
    resp = client.post(
        "/plan",
        json={"graph": doc, "task": TASKS["chair"], "start": {"position": [10.0, 0.5, 0.0]}},
    )
    assert resp.status_code == 200, resp.text
    assert resp.json()["room_order"][0]["room"] == "R(2)"  # the lounge holds a chair and is nearest


# ----------------------------------------------------------------------------- /affordance
@requires_dsg
def test_affordance_on_a_hydra_graph_uses_nodesymbol_ids_and_mapped_labels(
    client: TestClient, doc: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": doc})
    assert resp.status_code == 200, resp.text
    nodes = resp.json()["nodes"]
    assert [n["id"] for n in nodes] == [str(sd.NodeSymbol(c, i)) for c, i in OBJECTS]
    for n in nodes:
        assert n["category"] == category_of(n["id"])
        assert math.isclose(sum(n["affordances"].values()), 1.0, abs_tol=1e-4)


@requires_dsg
def test_converter_warnings_reach_the_response(client: TestClient, tmp_path: Path) -> None:
    doc = hydra_document(tmp_path, with_agent=True)
    warnings = client.post("/affordance", json={"graph": doc}).json()["warnings"]
    assert any(w.startswith("Spark-DSG import: skipped 1 node(s)") for w in warnings), warnings


# ----------------------------------------------------------------------------- graph_format
@requires_dsg
@pytest.mark.parametrize("path", ["/affordance", "/plan"])
def test_auto_detection_and_explicit_spark_dsg_format_give_the_same_answer(
    client: TestClient, doc: dict[str, Any], path: str
) -> None:
    body: dict[str, Any] = {"graph": doc}
    if path == "/plan":
        body |= {"task": TASKS["fabric"], "start": {"node": "R(1)"}}
    auto = client.post(path, json=body)
    explicit = client.post(path, json={**body, "graph_format": "spark_dsg"})
    assert auto.status_code == explicit.status_code == 200
    assert auto.json() == explicit.json()


@requires_dsg
def test_scene_graph_format_reads_a_spark_dsg_document_as_our_shape(
    client: TestClient, doc: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": doc, "graph_format": "scene_graph"})
    assert resp.status_code == 422
    locs = [d["loc"] for d in resp.json()["detail"]]
    assert ["body", "graph", "nodes", 0, "id"] in locs  # Spark-DSG ids are integers, ours strings


def test_spark_dsg_format_on_our_graph_is_422_naming_the_header(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": graph, "graph_format": "spark_dsg"})
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body", "graph"] and item["type"] == "graph_format_mismatch"
    assert "SPARK_DSG_header" in item["msg"]


def test_our_graph_is_still_read_when_graph_format_is_scene_graph(
    client: TestClient, graph: dict[str, Any]
) -> None:
    plain = client.post("/affordance", json={"graph": graph})
    forced = client.post("/affordance", json={"graph": graph, "graph_format": "scene_graph"})
    assert plain.status_code == forced.status_code == 200
    assert plain.json() == forced.json()


# ----------------------------------------------------------------------------- bad documents
def _drop_edges(d: dict[str, Any]) -> None:
    del d["edges"]


def _string_id(d: dict[str, Any]) -> None:
    d["nodes"][0]["id"] = "O(0)"


def _short_position(d: dict[str, Any]) -> None:
    d["nodes"][0]["attributes"]["position"] = [1.0, 2.0]


def _dangling_edge(d: dict[str, Any]) -> None:
    d["edges"][0]["source"] = 12345


def _metadata_not_object(d: dict[str, Any]) -> None:
    d["metadata"] = 5


def _metadata_string(d: dict[str, Any]) -> None:
    d["metadata"] = "AAA"  # the library takes it; the schema says an object


def _unknown_attributes(d: dict[str, Any]) -> None:
    d["nodes"][0]["attributes"]["type"] = "TeapotAttributes"


def _header_only(d: dict[str, Any]) -> None:
    header = d["SPARK_DSG_header"]
    d.clear()
    d["SPARK_DSG_header"] = header


@requires_dsg
@pytest.mark.parametrize(
    ("breaks", "needle"),
    [
        (_drop_edges, "edges: Field required"),
        (_string_id, "nodes[0].id: Input should be a valid integer"),
        (_short_position, "[3, 1] from 2 values"),
        (_dangling_edge, "12345"),
        (_metadata_not_object, "metadata: Input should be a valid dictionary"),
        (_metadata_string, "metadata: Input should be a valid dictionary"),
        (_unknown_attributes, "invalid attributes"),
        (_header_only, "nodes: Field required"),
    ],
)
@pytest.mark.parametrize("path", ["/affordance", "/plan"])
def test_malformed_spark_dsg_document_is_422_naming_the_problem(
    client: TestClient, doc: dict[str, Any], breaks: Any, needle: str, path: str
) -> None:
    bad = copy.deepcopy(doc)
    breaks(bad)
    body: dict[str, Any] = {"graph": bad}
    if path == "/plan":
        body |= {"task": TASKS["chair"], "start": {"node": "R(0)"}}
    resp = client.post(path, json=body)
    assert resp.status_code == 422, resp.text
    detail = resp.json()["detail"]
    assert all(d["loc"][:2] == ["body", "graph"] for d in detail)
    assert any(needle in d["msg"] and "Spark-DSG" in d["msg"] for d in detail), detail


@requires_dsg
def test_spark_dsg_node_count_limit_is_413(doc: dict[str, Any]) -> None:
    with TestClient(create_app(make_settings(max_nodes=4))) as small:
        resp = small.post("/affordance", json={"graph": doc})
    assert resp.status_code == 413
    assert resp.json()["detail"][0]["loc"] == ["body", "graph", "nodes"]


# ----------------------------------------------------------------------------- missing extra
@pytest.mark.parametrize("path", ["/affordance", "/plan"])
def test_spark_dsg_without_the_extra_is_422_naming_it(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, path: str
) -> None:
    doc = examples.example(examples.EXAMPLE_SPARK_DSG)
    monkeypatch.setitem(sys.modules, "spark_dsg", None)  # makes `import spark_dsg` fail
    body: dict[str, Any] = {"graph": doc}
    if path == "/plan":
        body |= {"task": TASKS["chair"], "start": {"node": "R(0)"}}
    resp = client.post(path, json=body)
    assert resp.status_code == 422
    (item,) = resp.json()["detail"]
    assert item["type"] == "missing_extra" and item["loc"] == ["body", "graph"]
    assert "pip install 'ceci-planner[hydra]'" in item["msg"]


def test_our_graph_needs_no_extra(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, graph: dict[str, Any]
) -> None:
    monkeypatch.setitem(sys.modules, "spark_dsg", None)
    assert client.post("/affordance", json={"graph": graph}).status_code == 200


# ----------------------------------------------------------------------------- docs
@requires_dsg
def test_the_openapi_spark_dsg_example_plans(client: TestClient) -> None:
    schema = client.get("/openapi.json").json()["components"]["schemas"]["PlanRequest"]
    graph = schema["properties"]["graph"]
    (spark,) = [alt for alt in graph["anyOf"] if alt.get("title") == "SparkDsgGraph"]
    assert "SPARK_DSG_header" in spark["description"]
    (example,) = spark["examples"]
    assert schema["properties"]["graph_format"]["anyOf"][0]["enum"] == ["scene_graph", "spark_dsg"]
    resp = client.post(
        "/plan",
        json={"graph": example, "task": TASKS["container_solids"], "start": {"node": "R(1)"}},
    )
    assert resp.status_code == 200, resp.text
    assert resp.json()["targets"][0]["id"] == "O(1)"  # the example's trash can
