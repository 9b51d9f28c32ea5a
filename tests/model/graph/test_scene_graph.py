"""Scene-graph validation and its JSON form."""

from __future__ import annotations

import math
from typing import Any

import pytest

from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph, SceneGraphError


def small_graph() -> dict[str, Any]:
    return {
        "nodes": [
            {"id": "b", "layer": "building", "label": "building"},
            {"id": "r1", "layer": "room", "label": "room", "position": [0, 0, 0]},
            {"id": "r2", "layer": "room", "label": "room", "position": [5, 0, 0]},
            {"id": "p1", "layer": "place", "label": "place", "position": [5, 1, 0]},
            {"id": "c1", "layer": "object", "label": "chair", "raw_label": "office chair"},
            {"id": "d1", "layer": "object", "label": "desk", "position": [0.5, 0.5, 0]},
            {"id": "t1", "layer": "object", "label": "towel", "position": [5, 1, 0.5]},
        ],
        "edges": [
            {"source": "b", "target": "r1"},
            {"source": "b", "target": "r2", "relation": "contains"},
            {"source": "r1", "target": "c1"},
            {"source": "r1", "target": "d1"},
            {"source": "r2", "target": "p1"},
            {"source": "p1", "target": "t1"},
            {"source": "r1", "target": "r2", "relation": "adjacent"},
        ],
    }


def problems_of(data: dict[str, Any]) -> list[str]:
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data)
    return [str(p) for p in info.value.problems]


def test_valid_graph_queries() -> None:
    g = SceneGraph.from_dict(small_graph())
    assert len(g) == 7
    assert g.room_of("c1") == "r1"
    assert g.room_of("t1") == "r2"  # through the place
    assert g.parent("t1") == "p1"
    assert g.children("r1") == ["c1", "d1"]
    assert g.objects_by_room() == {"r1": ["c1", "d1"], "r2": ["t1"]}
    assert [e.target for e in g.adjacent_edges()] == ["r2"]
    assert g.node("c1").raw_label == "office chair"
    assert g.node("d1").position == (0.5, 0.5, 0.0)
    assert g.warnings == []


def test_json_round_trip() -> None:
    data = small_graph()
    g = SceneGraph.from_dict(data)
    again = SceneGraph.from_dict(g.to_dict())
    assert again.to_dict() == g.to_dict()
    assert [n.id for n in again.nodes] == [n["id"] for n in data["nodes"]]
    # relation defaults to contains and is always written out
    assert all("relation" in e for e in g.to_dict()["edges"])


def test_object_without_room_warns_and_lies_in_building() -> None:
    data = small_graph()
    data["nodes"].append({"id": "loose", "layer": "object", "label": "lamp"})
    data["edges"].append({"source": "b", "target": "loose"})
    g = SceneGraph.from_dict(data)
    assert g.room_of("loose") is None
    assert g.ancestor("loose", Layer.BUILDING) == "b"
    assert len(g.warnings) == 1 and "'loose'" in g.warnings[0]


def _with(nodes: list[dict[str, Any]] | None = None, edges: list[dict[str, Any]] | None = None):
    data = small_graph()
    data["nodes"] += nodes or []
    data["edges"] += edges or []
    return data


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (_with(nodes=[{"id": "c1", "layer": "object", "label": "lamp"}]), "duplicate node id 'c1'"),
        (_with(edges=[{"source": "r1", "target": "ghost"}]), "unknown node(s) 'ghost'"),
        (_with(edges=[{"source": "r1", "target": "r1", "relation": "adjacent"}]), "self-loop"),
        (
            _with(
                nodes=[
                    {"id": "x", "layer": "room", "label": "room"},
                    {"id": "y", "layer": "room", "label": "room"},
                ],
                edges=[{"source": "x", "target": "y"}, {"source": "y", "target": "x"}],
            ),
            "containment cycle among ['x', 'y']",
        ),
        (_with(edges=[{"source": "c1", "target": "r2"}]), "a room cannot be inside a object"),
        (_with(edges=[{"source": "r2", "target": "c1"}]), "node 'c1' has two parents"),
        (
            _with(edges=[{"source": "r1", "target": "d1", "relation": "adjacent"}]),
            "adjacent edges must join two rooms or two places",
        ),
        (
            _with(
                nodes=[{"id": "n", "layer": "object", "label": "lamp", "position": [0, 1e999, 0]}]
            ),
            "position [0.0, inf, 0.0] has NaN or infinite coordinates",
        ),
        ({"nodes": [], "edges": []}, "graph is empty"),
        (_with(nodes=[{"id": "q", "layer": "floor", "label": "x"}]), "unknown layer 'floor'"),
        (_with(nodes=[{"id": "q", "layer": "object", "label": ""}]), "q.label"),
        (
            _with(nodes=[{"id": "q", "layer": "object", "label": "x", "position": [1, 2]}]),
            "q.position",
        ),
        (
            _with(edges=[{"source": "r1", "target": "d1", "relation": "near"}]),
            "unknown relation 'near'",
        ),
        (_with(edges=[{"source": "r1", "target": "c1"}]), "duplicate edge"),
    ],
    ids=[
        "duplicate-id",
        "unknown-node",
        "self-loop",
        "containment-cycle",
        "child-above-parent",
        "two-parents",
        "adjacent-across-layers",
        "non-finite-coordinate",
        "empty-graph",
        "bad-layer",
        "empty-label",
        "short-position",
        "bad-relation",
        "duplicate-edge",
    ],
)
def test_each_problem_is_named(data: dict[str, Any], expected: str) -> None:
    found = problems_of(data)
    assert any(expected in p for p in found), found


def test_nan_coordinates_rejected_on_constructed_nodes() -> None:
    with pytest.raises(SceneGraphError) as info:
        SceneGraph([Node("r", Layer.ROOM, "room", (math.nan, 0.0, 0.0))])
    assert info.value.problems[0].loc == ("nodes", "r", "position")


def test_all_problems_reported_at_once() -> None:
    data = _with(
        nodes=[{"id": "c1", "layer": "object", "label": "lamp"}],
        edges=[{"source": "r1", "target": "ghost"}, {"source": "d1", "target": "d1"}],
    )
    found = problems_of(data)
    assert len(found) == 3
    assert found[0].startswith("nodes.7.id")
    assert found[1].startswith("edges.7")


def test_problem_locations_name_node_ids() -> None:
    data = _with(nodes=[{"id": "bad", "layer": "object", "label": "lamp", "position": "here"}])
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data)
    assert info.value.problems[0].loc == ("nodes", "bad", "position")


@pytest.mark.parametrize("payload", [[], "graph", 3, {"nodes": "x"}, {"nodes": [], "edges": {}}])
def test_wrong_top_level_types(payload: Any) -> None:
    with pytest.raises(SceneGraphError):
        SceneGraph.from_dict(payload)


def test_constructor_accepts_typed_nodes_and_edges() -> None:
    g = SceneGraph(
        [Node("b", Layer.BUILDING, "building"), Node("r", Layer.ROOM, "room")],
        [Edge("b", "r", Relation.CONTAINS)],
    )
    assert g.parent("r") == "b"
    assert "r" in g and "zz" not in g


@pytest.mark.parametrize(
    "raw",
    [
        {"id": "n", "layer": "object", "label": "chair"},
        {"id": "n", "layer": "room", "label": "room", "position": [1.5, 2.0, -3.25]},
        {"id": "n", "layer": "object", "label": "cup", "position": [1, 2, 3], "raw_label": "mug"},
        {"id": "n", "layer": "place", "label": "place", "metadata": {"k": [1]}},
    ],
)
def test_parsed_node_matches_constructed_node(raw: dict[str, Any]) -> None:
    parsed = SceneGraph.from_dict({"nodes": [raw]}).nodes[0]
    pos = raw.get("position")
    built = Node(
        raw["id"],
        Layer(raw["layer"]),
        raw["label"],
        tuple(float(v) for v in pos) if pos is not None else None,  # type: ignore[arg-type]
        raw.get("raw_label"),
        dict(raw.get("metadata", {})),
    )
    assert parsed == built and repr(parsed) == repr(built)
    assert parsed.position is None or all(type(v) is float for v in parsed.position)
    with pytest.raises(AttributeError):
        parsed.label = "other"  # type: ignore[misc]


def test_parsed_edges_match_constructed_edges_and_stay_frozen() -> None:
    graph = SceneGraph.from_dict(small_graph())
    built = {
        Edge(e["source"], e["target"], Relation(e.get("relation", "contains")))
        for e in small_graph()["edges"]
    }
    assert set(graph.edges) == built
    assert {hash(e) for e in graph.edges} == {hash(e) for e in built}
    with pytest.raises(AttributeError):
        graph.edges[0].source = "x"  # type: ignore[misc]


def test_field_and_graph_problems_are_reported_together() -> None:
    data = _with(
        nodes=[
            {"id": "bad", "layer": "object", "label": "lamp", "position": [0, 1]},
            {"id": ["not", "a", "string"], "layer": "object", "label": "lamp"},
            {"id": "d1", "layer": "object", "label": "lamp"},
        ],
        edges=[{"source": "r1", "target": "ghost"}, {"source": "r1", "target": "bad"}],
    )
    found = problems_of(data)
    assert found[0].startswith("nodes.bad.position")
    assert found[1].startswith("nodes.8.id")
    # graph-level problems keep their input positions; the edge to 'bad' is not re-reported
    assert any(p.startswith("nodes.9.id: duplicate node id 'd1'") for p in found), found
    assert any(p.startswith("edges.7:") and "'ghost'" in p for p in found), found
    assert not any("edges.8" in p for p in found), found
