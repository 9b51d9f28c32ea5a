"""`SceneGraph`: a validated building → room → (place →) object graph and its queries."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from model.graph.checks import Structure, check_structure, node_value_problems
from model.graph.document import document_parts, parse_document
from model.graph.errors import Problem, SceneGraphError
from model.graph.types import LAYER_RANK, Edge, GraphLimits, Layer, Node, Position, Relation

__all__ = [
    "LAYER_RANK",
    "Edge",
    "Layer",
    "Node",
    "Position",
    "Problem",
    "Relation",
    "SceneGraph",
    "SceneGraphError",
]


class SceneGraph:
    """A validated building → room → (place →) object graph."""

    __slots__ = (
        "_child_rows",
        "_children",
        "_index",
        "_parent",
        "_room",
        "edges",
        "metadata",
        "nodes",
        "warnings",
    )

    def __init__(
        self,
        nodes: Iterable[Node],
        edges: Iterable[Edge] = (),
        metadata: Mapping[str, Any] | None = None,
    ):
        node_list, edge_list = list(nodes), list(edges)
        structure = check_structure(node_list, edge_list, node_value_problems(node_list))
        self._init(node_list, edge_list, dict(metadata or {}), structure)

    @classmethod
    def from_checked(
        cls,
        nodes: list[Node],
        edges: list[Edge],
        metadata: dict[str, Any],
        structure: Structure,
    ) -> SceneGraph:
        """The graph of nodes whose values are already valid (decoded) and their structure."""
        graph = cls.__new__(cls)
        graph._init(nodes, edges, metadata, structure)
        return graph

    def _init(
        self, nodes: list[Node], edges: list[Edge], metadata: dict[str, Any], s: Structure
    ) -> None:
        self.nodes: tuple[Node, ...] = tuple(nodes)
        self.edges: tuple[Edge, ...] = tuple(edges)
        self.metadata: dict[str, Any] = metadata
        self._index: dict[str, int] = s.index  # id → row
        self._parent: list[int] = s.parent  # row → parent row, -1: none
        self._room: list[int] = s.room  # row → nearest room ancestor row, -1: none
        self._child_rows: list[int] = s.child_rows  # rows with a parent, in edge order
        self._children: dict[str, list[str]] | None = None  # built on first use
        self.warnings: list[str] = list(s.warnings)

    # ------------------------------------------------------------------- queries
    def __len__(self) -> int:
        return len(self.nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self.nodes)

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._index

    def node(self, node_id: str) -> Node:
        """The node with this id; KeyError if absent."""
        return self.nodes[self._index[node_id]]

    def parent(self, node_id: str) -> str | None:
        """The `contains` parent of a node, or None."""
        i = self._index.get(node_id)
        if i is None:
            return None
        p = self._parent[i]
        return self.nodes[p].id if p >= 0 else None

    def children(self, node_id: str) -> list[str]:
        """The `contains` children of a node, in edge order."""
        if self._children is None:
            kids: dict[str, list[str]] = {}
            nodes, parent = self.nodes, self._parent
            for c in self._child_rows:
                kids.setdefault(nodes[parent[c]].id, []).append(nodes[c].id)
            self._children = kids
        return list(self._children.get(node_id, ()))

    def ancestor(self, node_id: str, layer: Layer) -> str | None:
        """The nearest `contains` ancestor in `layer`, or None."""
        i = self._index.get(node_id)
        if i is None:
            return None
        nodes, parent = self.nodes, self._parent
        p = parent[i]
        while p >= 0:
            if nodes[p].layer is layer:
                return nodes[p].id
            p = parent[p]
        return None

    def room_of(self, node_id: str) -> str | None:
        """The room an object (or place) lies in, following place → room if needed."""
        i = self._index.get(node_id)
        if i is None:
            return None
        r = self._room[i]
        return self.nodes[r].id if r >= 0 else None

    def nodes_in(self, layer: Layer) -> list[Node]:
        """All nodes of one layer, in input order."""
        return [n for n in self.nodes if n.layer is layer]

    def objects_in_room(self, room_id: str) -> list[str]:
        """Object ids whose room ancestor is `room_id`, in input order."""
        return self.objects_by_room().get(room_id, [])

    def objects_by_room(self) -> dict[str | None, list[str]]:
        """Object ids grouped by room ancestor (None: no room), in input order."""
        out: dict[str | None, list[str]] = {}
        for n in self.nodes:
            if n.layer is Layer.OBJECT:
                out.setdefault(self.room_of(n.id), []).append(n.id)
        return out

    def adjacent_edges(self) -> list[Edge]:
        """All `adjacent` edges."""
        return [e for e in self.edges if e.relation is Relation.ADJACENT]

    # ------------------------------------------------------------------ JSON form
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], limits: GraphLimits | None = None) -> SceneGraph:
        """Parse the JSON form `{"nodes": [...], "edges": [...]}`, within `limits`. Raises
        SceneGraphError (GraphTooLargeError for too many nodes) naming every problem."""
        return cls.from_checked(*parse_document(data, limits))

    @classmethod
    def from_document(cls, doc: Any) -> SceneGraph | None:
        """The graph of a decoded document struct, or None when a value needs a closer look.
        Raises SceneGraphError for graph-level problems."""
        parts = document_parts(doc)
        return None if parts is None else cls.from_checked(*parts)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form; optional fields appear only when set."""
        nodes: list[dict[str, Any]] = []
        for n in self.nodes:
            d: dict[str, Any] = {"id": n.id, "layer": n.layer.value, "label": n.label}
            if n.position is not None:
                d["position"] = list(n.position)
            if n.raw_label is not None:
                d["raw_label"] = n.raw_label
            if n.metadata:
                d["metadata"] = dict(n.metadata)
            nodes.append(d)
        edges = [
            {"source": e.source, "target": e.target, "relation": e.relation.value}
            for e in self.edges
        ]
        out: dict[str, Any] = {"nodes": nodes, "edges": edges}
        if self.metadata:
            out["metadata"] = dict(self.metadata)
        return out
