"""Spark-DSG (Hydra) graphs in and out: layers, labels, ids, edges, annotation, missing extra."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph
from model.interop.extras import MissingExtraError
from model.interop.spark_dsg import from_spark_dsg, load_spark_dsg_json
from model.interop.spark_dsg_export import annotate_spark_dsg, to_spark_dsg
from model.interop.spark_dsg_io import (
    SPARK_DSG_HEADER,
    SparkDsgError,
    dump_spark_dsg_json,
    is_spark_dsg_document,
    load_spark_dsg,
    save_spark_dsg,
)
from tests.model.interop.mappings import small_mapping

try:
    import spark_dsg as sd
except ImportError:  # the optional extra is absent: only the missing-extra tests run
    sd = None

requires_dsg = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")


def sym(category: str, index: int) -> Any:
    return sd.NodeSymbol(category, index)


def hydra_dsg() -> Any:
    """Hydra-style: objects under places under rooms, room and place adjacency, labelspaces,
    an agent node, and an object linked to both its place and its room."""
    dsg = sd.DynamicSceneGraph()

    def add(layer: str, s: Any, attrs_cls: str, pos: list[float], **fields: Any) -> None:
        attrs = getattr(sd, attrs_cls)()
        attrs.position = pos
        for k, v in fields.items():
            setattr(attrs, k, v)
        assert dsg.add_node(layer, s, attrs)

    add("ROOMS", sym("R", 0), "RoomNodeAttributes", [0.0, 0.0, 1.0], semantic_label=1)
    add("ROOMS", sym("R", 1), "RoomNodeAttributes", [5.0, 0.0, 1.0], semantic_label=2)
    add("PLACES", sym("p", 0), "PlaceNodeAttributes", [0.0, 0.5, 0.0])
    add("PLACES", sym("p", 1), "PlaceNodeAttributes", [5.0, 0.5, 0.0])
    add("OBJECTS", sym("O", 0), "ObjectNodeAttributes", [0.0, 1.0, 0.4], name="office chair")
    add("OBJECTS", sym("O", 1), "ObjectNodeAttributes", [5.0, 1.0, 0.4], semantic_label=5)
    add(
        "OBJECTS",
        sym("O", 2),
        "ObjectNodeAttributes",
        [5.0, 2.0, 0.4],
        name="lamp",
        is_active=True,
        is_predicted=True,
    )
    agent = sd.AgentNodeAttributes()
    agent.position = [0.0, 0.0, 0.0]
    agent.world_R_body = sd.Quaternion(1.0, 0.0, 0.0, 0.0)  # unset, it is uninitialized memory
    assert dsg.add_node(2, sym("a", 0), agent, sd.PartitionId("a"))
    for parent, child in [
        (sym("R", 0), sym("R", 1)),  # room adjacency
        (sym("p", 0), sym("p", 1)),  # place adjacency
        (sym("R", 0), sym("p", 0)),
        (sym("R", 1), sym("p", 1)),
        (sym("p", 0), sym("O", 0)),
        (sym("R", 0), sym("O", 0)),  # second parent: the place wins
        (sym("p", 1), sym("O", 1)),
        (sym("R", 1), sym("O", 2)),  # room → object directly
        (sym("p", 0), sym("a", 0)),  # to the skipped agent
    ]:
        assert dsg.insert_edge(parent, child)
    dsg.set_labelspace(sd.Labelspace({1: "kitchen", 2: "bedroom"}), "ROOMS")
    dsg.set_labelspace(sd.Labelspace({5: "sofa"}), 2, 0)
    return dsg


def our_graph(ids: dict[str, str]) -> SceneGraph:
    """A small graph of ours; `ids` renames the canonical ids b, r1, r2, p1, c1, l1."""
    i = ids.get
    nodes = [
        Node(i("b", "b"), Layer.BUILDING, "building"),
        Node(i("r1", "r1"), Layer.ROOM, "room", (0.0, 0.0, 0.0)),
        Node(i("r2", "r2"), Layer.ROOM, "kitchen", (5.0, 0.0, 0.0), "kitchen"),
        Node(i("p1", "p1"), Layer.PLACE, "place", (5.0, 1.0, 0.0)),
        Node(i("c1", "c1"), Layer.OBJECT, "chair", (0.5, 0.5, 0.0), "office chair", {"k": [1]}),
        Node(i("l1", "l1"), Layer.OBJECT, "lamp", None, None, {"is_active": True}),
    ]
    edges = [
        Edge(i("b", "b"), i("r1", "r1")),
        Edge(i("b", "b"), i("r2", "r2")),
        Edge(i("r1", "r1"), i("c1", "c1")),
        Edge(i("r2", "r2"), i("p1", "p1")),
        Edge(i("p1", "p1"), i("l1", "l1")),
        Edge(i("r1", "r1"), i("r2", "r2"), Relation.ADJACENT),
    ]
    return SceneGraph(nodes, edges, {"scene": "test"})


def edge_sets(g: SceneGraph) -> tuple[set[tuple[str, str]], set[frozenset[str]]]:
    contains = {(e.source, e.target) for e in g.edges if e.relation is Relation.CONTAINS}
    adjacent = {frozenset((e.source, e.target)) for e in g.adjacent_edges()}
    return contains, adjacent


# ----------------------------------------------------------------------------- Spark-DSG in
@requires_dsg
def test_hydra_graph_saved_to_json_loads_with_layers_labels_edges_and_flags(
    tmp_path: Path,
) -> None:
    path = tmp_path / "hydra.json"
    hydra_dsg().save(str(path), False)
    converted = load_spark_dsg_json(path, small_mapping())
    g = converted.graph

    layers = {n.id: n.layer for n in g.nodes}
    assert layers == {
        "building": Layer.BUILDING,
        "R(0)": Layer.ROOM,
        "R(1)": Layer.ROOM,
        "p(0)": Layer.PLACE,
        "p(1)": Layer.PLACE,
        "O(0)": Layer.OBJECT,
        "O(1)": Layer.OBJECT,
        "O(2)": Layer.OBJECT,
    }
    # name → raw mapping; semantic_label → labelspace (by layer name and by layer key).
    assert (g.node("O(0)").label, g.node("O(0)").raw_label) == ("chair", "office chair")
    assert (g.node("O(1)").label, g.node("O(1)").raw_label) == ("sofa", "sofa")
    assert (g.node("R(0)").raw_label, g.node("R(1)").raw_label) == ("kitchen", "bedroom")
    assert g.node("O(2)").metadata == {"is_active": True, "is_predicted": True}
    assert g.node("O(0)").position == (0.0, 1.0, 0.4)

    contains, adjacent = edge_sets(g)
    assert contains == {
        ("building", "R(0)"),
        ("building", "R(1)"),
        ("R(0)", "p(0)"),
        ("R(1)", "p(1)"),
        ("p(0)", "O(0)"),
        ("p(1)", "O(1)"),
        ("R(1)", "O(2)"),
    }
    assert adjacent == {frozenset(("R(0)", "R(1)")), frozenset(("p(0)", "p(1)"))}
    assert g.room_of("O(1)") == "R(1)"
    assert g.node("building").metadata == {"synthesized": True}

    assert converted.id_map["O(1)"] == sym("O", 1).value
    assert "building" not in converted.id_map
    assert any("partition 97" in w for w in converted.warnings)  # the agent
    assert any("extra parent" in w for w in converted.warnings)
    assert g.metadata["import_warnings"] == converted.warnings


@requires_dsg
@pytest.mark.parametrize("form", ["path", "text", "document"])
def test_load_spark_dsg_json_accepts_path_text_and_document(tmp_path: Path, form: str) -> None:
    path = tmp_path / "hydra.json"
    hydra_dsg().save(str(path), False)
    text = path.read_text()
    source: Any = {"path": path, "text": text, "document": json.loads(text)}[form]
    expected = from_spark_dsg(hydra_dsg(), small_mapping()).graph.to_dict()
    assert load_spark_dsg_json(source, small_mapping()).graph.to_dict() == expected


@requires_dsg
def test_saved_json_top_level_keys_start_with_header(tmp_path: Path) -> None:
    path = tmp_path / "hydra.json"
    save_spark_dsg(hydra_dsg(), path, include_mesh=False)
    doc = json.loads(path.read_text())
    assert next(iter(doc)) == SPARK_DSG_HEADER
    assert {"nodes", "edges", "metadata", "layer_keys", "layer_names"} <= set(doc)
    assert is_spark_dsg_document(doc)
    assert not is_spark_dsg_document(our_graph({}).to_dict())


@requires_dsg
def test_existing_building_gets_the_parentless_rooms() -> None:
    dsg = hydra_dsg()
    attrs = sd.SemanticNodeAttributes()
    attrs.position = [0.0, 0.0, 5.0]
    dsg.add_node("BUILDINGS", sym("B", 0), attrs)
    g = from_spark_dsg(dsg, small_mapping()).graph
    assert [n.id for n in g.nodes_in(Layer.BUILDING)] == ["B(0)"]
    assert g.parent("R(0)") == "B(0)" and g.parent("R(1)") == "B(0)"


@requires_dsg
@pytest.mark.parametrize(
    ("source", "fragment"),
    [
        ({"nodes": []}, "not a Spark-DSG graph"),
        ('{"SPARK_DSG_header": {}, "nodes": 3}', "not a readable Spark-DSG graph"),
        ("{not json", "not valid JSON"),
        ("/nonexistent/graph.json", "no such file"),
    ],
)
def test_unreadable_sources_raise_spark_dsg_error(source: Any, fragment: str) -> None:
    with pytest.raises(SparkDsgError, match=fragment):
        load_spark_dsg(source)


# ----------------------------------------------------------------------------- round trip
SYMBOL_IDS = {"b": "B(0)", "r1": "R(1)", "r2": "R(2)", "p1": "p(7)", "c1": "O(3)", "l1": "O(4)"}


@requires_dsg
@pytest.mark.parametrize("ids", [SYMBOL_IDS, {}], ids=["nodesymbol-ids", "free-form-ids"])
def test_round_trip_ours_to_spark_dsg_and_back_keeps_everything(ids: dict[str, str]) -> None:
    original = our_graph(ids)
    dsg, id_map = to_spark_dsg(original)
    back = from_spark_dsg(dsg, small_mapping()).graph

    assert [n.id for n in back.nodes] == [n.id for n in original.nodes]
    for node in original.nodes:
        got = back.node(node.id)
        assert (got.layer, got.label, got.raw_label, got.position, dict(got.metadata)) == (
            node.layer,
            node.label,
            node.raw_label,
            node.position,
            dict(node.metadata),
        )
    assert edge_sets(back) == edge_sets(original)
    assert back.metadata["scene"] == "test"
    assert set(id_map) == {n.id for n in original.nodes}
    assert from_spark_dsg(dsg, small_mapping()).id_map == id_map


@requires_dsg
@pytest.mark.parametrize("ids", [SYMBOL_IDS, {}], ids=["nodesymbol-ids", "free-form-ids"])
def test_to_spark_dsg_id_map_and_symbols(ids: dict[str, str]) -> None:
    dsg, id_map = to_spark_dsg(our_graph(ids))
    symbols = {str(sd.NodeSymbol(v)) for v in id_map.values()}
    if ids:
        assert symbols == set(SYMBOL_IDS.values())  # NodeSymbol-like ids are kept
    else:
        assert symbols == {"B(0)", "R(0)", "R(1)", "p(0)", "O(0)", "O(1)"}  # fresh per layer
    node = dsg.get_node(sd.NodeSymbol(id_map[ids.get("c1", "c1")]))
    assert node.attributes.name == "office chair"
    assert dsg.get_node(sd.NodeSymbol(id_map[ids.get("l1", "l1")])).attributes.is_active


# ----------------------------------------------------------------------------- annotation
@requires_dsg
def test_annotate_save_reload_shows_affordances_and_plan(tmp_path: Path) -> None:
    dsg = hydra_dsg()
    converted = from_spark_dsg(dsg, small_mapping())
    affordances = {"O(0)": {"sit": 0.75, "stand_on": 0.25}, "O(1)": {"sit": 1.0}}
    plan = {"task": "sit down", "steps": [{"node": "O(0)", "cost": 3.5}]}
    annotated = annotate_spark_dsg(dsg, affordances, plan, converted.id_map)
    path = save_spark_dsg(annotated, tmp_path / "annotated.json", include_mesh=False)

    reloaded = sd.DynamicSceneGraph.load(str(path))
    for nid, dist in affordances.items():
        node = reloaded.get_node(sd.NodeSymbol(converted.id_map[nid]))
        assert dict(node.attributes.metadata.get())["affordance"] == dist
    meta = dict(reloaded.metadata.get())
    assert meta["plan"] == plan
    assert reloaded.get_labelspace(2, 0).get_category(5) == "sofa"  # labelspaces kept
    assert "plan" not in dict(dsg.metadata.get())  # the input is untouched
    assert dump_spark_dsg_json(annotated, include_mesh=False)["metadata"]["plan"] == plan


@requires_dsg
def test_annotate_reports_every_bad_entry_at_once() -> None:
    dsg = hydra_dsg()
    id_map = from_spark_dsg(dsg, small_mapping()).id_map
    bad = {"ghost": {"sit": 0.5}, "O(0)": {"sit": float("nan")}, "R(9)": {"sit": 1.0}}
    with pytest.raises(SparkDsgError) as info:
        annotate_spark_dsg(dsg, bad, None, {**id_map, "R(9)": sym("R", 9).value})
    text = str(info.value)
    assert len(info.value.problems) == 3
    assert "'ghost'" in text and "nan" in text and "not in the DSG" in text


# ----------------------------------------------------------------------------- missing extra
@pytest.mark.parametrize(
    "call",
    [
        lambda: load_spark_dsg_json("{}"),
        lambda: from_spark_dsg(object()),
        lambda: to_spark_dsg(our_graph({})),
        lambda: annotate_spark_dsg(object(), {}, None, {}),
    ],
    ids=["load", "from", "to", "annotate"],
)
def test_missing_spark_dsg_raises_error_naming_the_extra(
    monkeypatch: pytest.MonkeyPatch, call: Any
) -> None:
    monkeypatch.setitem(sys.modules, "spark_dsg", None)  # makes `import spark_dsg` fail
    with pytest.raises(MissingExtraError, match=r"pip install 'ceci-planner\[hydra\]'"):
        call()
