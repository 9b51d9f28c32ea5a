"""Node-link JSON round trip of our scene graph."""

from __future__ import annotations

import json
from typing import Any

import networkx as nx
import pytest

from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph, SceneGraphError
from model.interop.node_link import (
    NodeLinkError,
    from_networkx,
    from_node_link,
    to_networkx,
    to_node_link,
)


def full_graph() -> SceneGraph:
    return SceneGraph(
        [
            Node("b", Layer.BUILDING, "building"),
            Node("r1", Layer.ROOM, "room", (0.0, 0.0, 0.0), None, {"mp3d_region_label": "bath"}),
            Node("r2", Layer.ROOM, "room", (5.0, 0.0, 0.0)),
            Node("p1", Layer.PLACE, "place", (5.0, 1.0, 0.0)),
            Node("c1", Layer.OBJECT, "chair", None, "office chair", {"is_active": True}),
            Node("t1", Layer.OBJECT, "fabric", (5.0, 1.0, 0.5), "towel"),
        ],
        [
            Edge("b", "r1"),
            Edge("b", "r2"),
            Edge("r1", "c1"),
            Edge("r2", "p1"),
            Edge("p1", "t1"),
            Edge("r1", "r2", Relation.ADJACENT),
            Edge("r2", "r1", Relation.ADJACENT),
        ],
        {"scene": "00800-TEEsavR23oF", "levels": [0]},
    )


def single_node() -> SceneGraph:
    return SceneGraph([Node("o", Layer.OBJECT, "lamp")])


@pytest.mark.parametrize("make", [full_graph, single_node], ids=["full", "single-node"])
def test_round_trip_is_lossless_through_json(make: Any) -> None:
    graph = make()
    text = json.dumps(to_node_link(graph))
    back = from_node_link(json.loads(text))
    assert back.to_dict() == graph.to_dict()
    assert back.warnings == graph.warnings


def test_document_uses_our_attribute_names_and_edges_key() -> None:
    data = to_node_link(full_graph())
    assert data["directed"] is True and data["multigraph"] is False
    assert "edges" in data and "links" not in data
    assert data["graph"] == {"scene": "00800-TEEsavR23oF", "levels": [0]}
    by_id = {n["id"]: n for n in data["nodes"]}
    assert by_id["c1"] == {
        "id": "c1",
        "layer": "object",
        "label": "chair",
        "raw_label": "office chair",
        "metadata": {"is_active": True},
    }
    assert {"source": "r1", "target": "r2", "relation": "adjacent"} in data["edges"]


def test_reads_plain_networkx_output_including_legacy_links_key() -> None:
    g = to_networkx(full_graph())
    data = nx.node_link_data(g, edges="links")
    got, want = from_node_link(data).to_dict(), full_graph().to_dict()
    assert got["nodes"] == want["nodes"] and got["metadata"] == want["metadata"]
    # networkx groups edges by source node, so only the order differs.
    assert sorted(map(str, got["edges"])) == sorted(map(str, want["edges"]))


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"directed": False}, "undirected"),
        ({"multigraph": True}, "multigraph"),
        ({"nodes": "x"}, "'nodes' list"),
        ({"edges": [{"source": "b"}]}, "needs a 'source' and 'target'"),
        ({"nodes": [{"layer": "room"}]}, "has no 'id'"),
    ],
)
def test_unusable_documents_raise_node_link_error(change: dict[str, Any], fragment: str) -> None:
    data = {**to_node_link(full_graph()), **change}
    with pytest.raises(NodeLinkError, match=fragment):
        from_node_link(data)


def test_invalid_graph_in_valid_document_raises_scene_graph_error() -> None:
    data = to_node_link(full_graph())
    data["nodes"][0]["layer"] = "floor"
    with pytest.raises(SceneGraphError, match="unknown layer 'floor'"):
        from_node_link(data)


def test_networkx_round_trip() -> None:
    g = full_graph()
    dg = to_networkx(g)
    assert isinstance(dg, nx.DiGraph)
    assert dg.nodes["c1"]["label"] == "chair"
    assert dg.edges["r1", "r2"]["relation"] == "adjacent"
    assert dg.graph == g.metadata
    back = from_networkx(dg)
    assert back.to_dict()["nodes"] == g.to_dict()["nodes"]
    # networkx orders edges by adjacency, not input order
    assert set(back.edges) == set(g.edges)
