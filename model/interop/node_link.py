"""Our `SceneGraph` to and from networkx: a `DiGraph`, and node-link JSON (`node_link_data`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from model.graph.scene_graph import SceneGraph

if TYPE_CHECKING:  # imported where used: reading node-link JSON never needs networkx
    import networkx as nx

EDGES_KEY = "edges"
LEGACY_EDGES_KEY = "links"  # networkx < 3.4 wrote edges under "links"


class NodeLinkError(ValueError):
    """A node-link document cannot be read as a scene graph; the message says why."""


def to_networkx(graph: SceneGraph) -> nx.DiGraph:
    """A DiGraph with node attributes layer/label/position/raw_label/metadata, edge `relation`."""
    import networkx as nx

    g = nx.DiGraph(**graph.metadata)
    for n in graph.nodes:
        g.add_node(
            n.id,
            layer=n.layer.value,
            label=n.label,
            position=list(n.position) if n.position is not None else None,
            raw_label=n.raw_label,
            metadata=dict(n.metadata),
        )
    for e in graph.edges:
        g.add_edge(e.source, e.target, relation=e.relation.value)
    return g


def from_networkx(g: nx.DiGraph) -> SceneGraph:
    """Inverse of `to_networkx`. Node ids are converted to strings. Raises SceneGraphError."""
    nodes = [
        {"id": str(nid), **{k: v for k, v in attrs.items() if v is not None}}
        for nid, attrs in g.nodes(data=True)
    ]
    edges = [
        {"source": str(u), "target": str(v), "relation": a.get("relation", "contains")}
        for u, v, a in g.edges(data=True)
    ]
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges, "metadata": dict(g.graph)})


def to_node_link(graph: SceneGraph) -> dict[str, Any]:
    """The node-link document of `graph` (JSON-ready when its metadata is), edges in our order."""
    import networkx as nx

    data: dict[str, Any] = nx.node_link_data(to_networkx(graph), edges=EDGES_KEY)
    data["nodes"] = [{k: v for k, v in n.items() if v is not None} for n in data["nodes"]]
    # networkx lists edges grouped by source node; keep the graph's own order instead.
    data[EDGES_KEY] = [
        {"source": e.source, "target": e.target, "relation": e.relation.value} for e in graph.edges
    ]
    return data


def from_node_link(data: Mapping[str, Any]) -> SceneGraph:
    """Parse a node-link document (``"edges"`` or ``"links"`` key); ids become strings, order
    is kept. Raises NodeLinkError for undirected, multigraph or malformed documents."""
    if not isinstance(data, Mapping):
        raise NodeLinkError("node-link document must be a JSON object")
    if data.get("directed") is False:
        raise NodeLinkError(
            "node-link document is undirected ('directed': false); a scene graph needs "
            "'directed': true because 'contains' edges run parent to child"
        )
    if data.get("multigraph") is True:
        raise NodeLinkError(
            "node-link document is a multigraph; expected 'multigraph': false "
            "(one edge per ordered node pair)"
        )
    edges_key = EDGES_KEY if EDGES_KEY in data or LEGACY_EDGES_KEY not in data else LEGACY_EDGES_KEY
    raw_nodes, raw_edges = data.get("nodes"), data.get(edges_key, [])
    if not isinstance(raw_nodes, list):
        raise NodeLinkError("node-link document needs a 'nodes' list")
    if not isinstance(raw_edges, list):
        raise NodeLinkError(f"node-link document's {edges_key!r} must be a list")
    nodes: list[dict[str, Any]] = []
    for i, n in enumerate(raw_nodes):
        if not isinstance(n, Mapping) or n.get("id") is None:
            raise NodeLinkError(f"malformed node-link document: nodes[{i}] has no 'id'")
        nodes.append({**{k: v for k, v in n.items() if v is not None}, "id": str(n["id"])})
    edges: list[dict[str, Any]] = []
    for j, e in enumerate(raw_edges):
        if not isinstance(e, Mapping) or e.get("source") is None or e.get("target") is None:
            raise NodeLinkError(
                f"malformed node-link document: {edges_key}[{j}] needs a 'source' and 'target'"
            )
        edges.append({"source": str(e["source"]), "target": str(e["target"]), **_relation(e)})
    graph_attrs = data.get("graph", {})
    if not isinstance(graph_attrs, Mapping):
        raise NodeLinkError("node-link document's 'graph' must be an object")
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges, "metadata": dict(graph_attrs)})


def _relation(edge: Mapping[str, Any]) -> dict[str, Any]:
    return {"relation": edge["relation"]} if edge.get("relation") is not None else {}
