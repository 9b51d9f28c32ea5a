"""Scene-graph validation details the fast paths must keep: exact cycle messages, which JSON
values take the checked parse, and `room_of` (memoized) agreeing with `ancestor`."""

from __future__ import annotations

from typing import Any

import pytest

from model.graph.scene_graph import Edge, Layer, Node, SceneGraph, SceneGraphError


def _problems(data: dict[str, Any]) -> list[tuple[tuple[str | int, ...], str]]:
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(data)
    return [(p.loc, p.msg) for p in info.value.problems]


def _nodes(spec: str) -> list[dict[str, Any]]:
    """'b:building r:room' → node dicts."""
    return [
        {"id": i, "layer": layer, "label": layer}
        for i, layer in (item.split(":") for item in spec.split())
    ]


def _edges(spec: str) -> list[dict[str, Any]]:
    """'b>r r>c' → contains edges."""
    return [{"source": s, "target": t} for s, t in (item.split(">") for item in spec.split())]


def test_two_separate_cycles_each_name_their_own_members() -> None:
    data = {
        "nodes": _nodes("a:room b:room c:room x:object y:object"),
        "edges": _edges("a>b b>c c>a x>y y>x"),
    }
    assert _problems(data) == [
        (
            ("edges", 0),
            "edge 'a' -> 'b' (contains) is part of a containment cycle among ['a', 'b', 'c']",
        ),
        (
            ("edges", 1),
            "edge 'b' -> 'c' (contains) is part of a containment cycle among ['a', 'b', 'c']",
        ),
        (
            ("edges", 2),
            "edge 'c' -> 'a' (contains) is part of a containment cycle among ['a', 'b', 'c']",
        ),
        (
            ("edges", 3),
            "edge 'x' -> 'y' (contains) is part of a containment cycle among ['x', 'y']",
        ),
        (
            ("edges", 4),
            "edge 'y' -> 'x' (contains) is part of a containment cycle among ['x', 'y']",
        ),
    ]


def test_cycle_members_include_nodes_reached_through_valid_downward_edges() -> None:
    # b → r → o are fine on their own, but o → b closes a cycle through all three.
    data = {"nodes": _nodes("b:building r:room o:object"), "edges": _edges("b>r r>o o>b")}
    found = _problems(data)
    assert [loc for loc, _ in found] == [("edges", 0), ("edges", 1), ("edges", 2)]
    assert all(msg.endswith("containment cycle among ['b', 'o', 'r']") for _, msg in found)


def test_duplicate_cycle_edge_is_reported_as_duplicate_and_tail_edges_are_not_cyclic() -> None:
    # x ⇄ y is a cycle; y → z hangs off it (z is not on the cycle).
    data = {
        "nodes": _nodes("x:room y:room z:object"),
        "edges": _edges("x>y y>x x>y y>z"),
    }
    assert _problems(data) == [
        (
            ("edges", 0),
            "edge 'x' -> 'y' (contains) is part of a containment cycle among ['x', 'y']",
        ),
        (
            ("edges", 1),
            "edge 'y' -> 'x' (contains) is part of a containment cycle among ['x', 'y']",
        ),
        (("edges", 2), "edge 'x' -> 'y' (contains) is a duplicate edge"),
    ]


def test_adjacent_edges_never_form_containment_cycles() -> None:
    data = {
        "nodes": _nodes("b:building r:room s:room"),
        "edges": [
            *_edges("b>r b>s"),
            {"source": "r", "target": "s", "relation": "adjacent"},
            {"source": "s", "target": "r", "relation": "adjacent"},
        ],
    }
    g = SceneGraph.from_dict(data)
    assert len(g.adjacent_edges()) == 2


@pytest.mark.parametrize(
    ("node", "loc", "msg"),
    [
        (
            {"id": "q", "layer": "object", "label": "x", "position": [1, True, 2]},
            ("nodes", "q", "position"),
            "position must be 3 numbers [x, y, z]",
        ),
        (
            {"id": "q", "layer": "object", "label": "x", "metadata": None},
            ("nodes", "q", "metadata"),
            "metadata must be an object",
        ),
        (
            {"id": "q", "layer": "object", "label": "x", "raw_label": 3},
            ("nodes", "q", "raw_label"),
            "raw_label must be a string",
        ),
        (
            {"id": "q", "layer": "object", "label": "   "},
            ("nodes", "q", "label"),
            "label must be a non-empty string",
        ),
        (
            {"id": "", "layer": "object", "label": "x"},
            ("nodes", 7, "id"),
            "id must be a non-empty string",
        ),
        (
            {"id": "q", "layer": ["object"], "label": "x"},
            ("nodes", "q", "layer"),
            "unknown layer ['object']; expected one of ['building', 'room', 'place', 'object']",
        ),
    ],
    ids=[
        "bool-coordinate",
        "null-metadata",
        "numeric-raw-label",
        "blank-label",
        "empty-id",
        "list-layer",
    ],
)
def test_malformed_node_fields_are_named_with_their_location(
    node: dict[str, Any], loc: tuple[str | int, ...], msg: str
) -> None:
    data = {
        "nodes": [*_nodes("b:building r1:room r2:room p:place c:object d:object t:object"), node]
    }
    assert _problems(data) == [(loc, msg)]


@pytest.mark.parametrize(
    ("edge", "loc", "msg"),
    [
        ({"source": "b", "target": 3}, ("edges", 0, "target"), "target must be a non-empty string"),
        (
            {"source": "", "target": "r"},
            ("edges", 0, "source"),
            "source must be a non-empty string",
        ),
        (
            {"source": "b", "target": "r", "relation": None},
            ("edges", 0, "relation"),
            "unknown relation None; expected one of ['contains', 'adjacent']",
        ),
        ("b>r", ("edges", 0), "edge must be an object"),
    ],
    ids=["numeric-target", "empty-source", "null-relation", "string-edge"],
)
def test_malformed_edges_are_named_with_their_location(
    edge: Any, loc: tuple[str | int, ...], msg: str
) -> None:
    assert _problems({"nodes": _nodes("b:building r:room"), "edges": [edge]}) == [(loc, msg)]


def test_json_numbers_and_tuples_parse_to_float_positions() -> None:
    g = SceneGraph.from_dict(
        {
            "nodes": [
                {"id": "b", "layer": "building", "label": "building", "position": [1, 2.5, -3]},
                {"id": "r", "layer": "room", "label": "room", "position": (0, 0, 1)},
            ],
            "edges": [{"source": "b", "target": "r"}],
        }
    )
    assert g.node("b").position == (1.0, 2.5, -3.0)
    assert all(type(v) is float for v in g.node("b").position or ())
    assert g.node("r").position == (0.0, 0.0, 1.0)


def test_room_of_agrees_with_ancestor_through_places_and_without_rooms() -> None:
    nodes = [
        Node("b", Layer.BUILDING, "building"),
        Node("r", Layer.ROOM, "room"),
        Node("p", Layer.PLACE, "place"),
        Node("o1", Layer.OBJECT, "chair"),
        Node("o2", Layer.OBJECT, "chair"),
        Node("q", Layer.PLACE, "place"),
        Node("o3", Layer.OBJECT, "chair"),
        Node("o4", Layer.OBJECT, "chair"),
    ]
    parent = {"r": "b", "p": "r", "o1": "p", "o2": "r", "q": "b", "o3": "q", "o4": "b"}
    g = SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])
    for n in nodes:  # twice: the second pass answers from the memo
        for _ in range(2):
            assert g.room_of(n.id) == g.ancestor(n.id, Layer.ROOM), n.id
    assert [g.room_of(i) for i in ("o1", "o2", "o3", "o4", "r", "b")] == [
        "r",
        "r",
        None,
        None,
        None,
        None,
    ]
    assert g.room_of("not-a-node") is None
    assert len(g.warnings) == 2  # o3 and o4 lie in no room


def test_edges_of_an_empty_graph_are_named_with_the_empty_graph() -> None:
    data = {"nodes": [], "edges": [{"source": "a", "target": "b", "relation": "adjacent"}]}
    assert _problems(data) == [
        (("nodes",), "graph is empty: at least one node is required"),
        (("edges", 0), "edge 'a' -> 'b' (adjacent) refers to unknown node(s) 'a', 'b'"),
    ]
