"""The scene-graph type shared by every package: nodes, edges, validation, JSON and networkx."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from math import isfinite
from typing import TYPE_CHECKING, Any, cast

if TYPE_CHECKING:  # imported where used: parsing and validation never need networkx
    import networkx as nx


class Layer(StrEnum):
    """Scene-graph layers, top to bottom."""

    BUILDING = "building"
    ROOM = "room"
    PLACE = "place"
    OBJECT = "object"


class Relation(StrEnum):
    """Edge relations. `contains` runs parent to child; `adjacent` is traversable."""

    CONTAINS = "contains"
    ADJACENT = "adjacent"


# Rank of each layer: a `contains` edge must go from a lower rank to a strictly higher one.
LAYER_RANK: dict[Layer, int] = {Layer.BUILDING: 0, Layer.ROOM: 1, Layer.PLACE: 2, Layer.OBJECT: 3}
_LAYER_OF: dict[str, Layer] = {v.value: v for v in Layer}  # JSON value → Layer, for the fast path
_RELATION_OF: dict[str, Relation] = {v.value: v for v in Relation}
_EMPTY: dict[str, Any] = {}  # default node metadata (never mutated: nodes get a copy)

Position = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Problem:
    """One validation problem. `loc` names where it is, e.g. ("nodes", 3, "id") or ("edges", 0)."""

    loc: tuple[str | int, ...]
    msg: str

    def __str__(self) -> str:
        return f"{'.'.join(str(p) for p in self.loc)}: {self.msg}"


class SceneGraphError(ValueError):
    """Raised once per validation, listing every problem found."""

    def __init__(self, problems: Iterable[Problem]):
        self.problems: list[Problem] = list(problems)
        super().__init__(
            f"invalid scene graph ({len(self.problems)} problem(s)): "
            + "; ".join(str(p) for p in self.problems[:20])
            + (" ..." if len(self.problems) > 20 else "")
        )


@dataclass(frozen=True, slots=True)
class Node:
    """A scene-graph node. `label` is the coarse class; `raw_label` the detector's original name."""

    id: str
    layer: Layer
    label: str
    position: Position | None = None
    raw_label: str | None = None
    metadata: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Edge:
    """A directed edge. For `adjacent` the direction carries no meaning."""

    source: str
    target: str
    relation: Relation = Relation.CONTAINS


# The parse fast path builds Node/Edge through their slot descriptors, skipping the frozen
# dataclass __init__ (one object.__setattr__ call per field). Same instances, about half the cost.
_new = object.__new__
_NODE_SET = tuple(
    Node.__dict__[f].__set__ for f in ("id", "layer", "label", "position", "raw_label", "metadata")
)
_EDGE_SET = tuple(Edge.__dict__[f].__set__ for f in ("source", "target", "relation"))


def _make_node(
    nid: str,
    layer: Layer,
    label: str,
    position: Position | None,
    raw_label: str | None,
    metadata: dict[str, Any],
    _s: tuple[Any, ...] = _NODE_SET,
) -> Node:
    """`Node(nid, layer, label, position, raw_label, metadata)` for already-checked fields."""
    node: Node = _new(Node)
    _s[0](node, nid)
    _s[1](node, layer)
    _s[2](node, label)
    _s[3](node, position)
    _s[4](node, raw_label)
    _s[5](node, metadata)
    return node


def _make_edge(
    source: str, target: str, relation: Relation, _s: tuple[Any, ...] = _EDGE_SET
) -> Edge:
    """`Edge(source, target, relation)` for already-checked fields."""
    edge: Edge = _new(Edge)
    _s[0](edge, source)
    _s[1](edge, target)
    _s[2](edge, relation)
    return edge


class SceneGraph:
    """A validated building → room → (place →) object graph.

    Construction validates; use `SceneGraph.from_dict` for JSON input. `warnings` lists
    non-fatal findings (objects with no room ancestor, which are treated as in the building).
    """

    __slots__ = (
        "_by_id",
        "_children",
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
        self.nodes: tuple[Node, ...] = tuple(nodes)
        self.edges: tuple[Edge, ...] = tuple(edges)
        self.metadata: dict[str, Any] = dict(metadata or {})
        self._by_id: dict[str, Node] = {}
        self._parent: dict[str, str] = {}
        self._children: dict[str, list[str]] = {}
        self._room: dict[str, str | None] = {}  # room_of memo, filled lazily (graph is immutable)
        self.warnings: list[str] = []
        self._validate()

    # ----------------------------------------------------------------- validation
    def _validate(self) -> None:
        problems: list[Problem] = []
        by_id = self._by_id
        if not self.nodes:
            problems.append(Problem(("nodes",), "graph is empty: at least one node is required"))
        for i, node in enumerate(self.nodes):
            nid = node.id
            if not isinstance(nid, str) or not nid:
                problems.append(Problem(("nodes", i, "id"), "id must be a non-empty string"))
                continue
            if nid in by_id:
                problems.append(Problem(("nodes", i, "id"), f"duplicate node id {nid!r}"))
                continue
            by_id[nid] = node
            pos = node.position
            if pos is not None:
                if len(pos) != 3:
                    problems.append(
                        Problem(("nodes", nid, "position"), "position must have 3 values [x, y, z]")
                    )
                elif not (isfinite(pos[0]) and isfinite(pos[1]) and isfinite(pos[2])):
                    problems.append(
                        Problem(
                            ("nodes", nid, "position"),
                            f"position {list(pos)} has NaN or infinite coordinates",
                        )
                    )
        first_edge_problem = len(problems)
        # Optimistic pass without cycle detection: a containment cycle needs an edge that does
        # not go down the layers, which this pass reports as a layer problem. Only then are the
        # cycles searched for and, if there are any, the edges checked again with them.
        if self._check_edges(problems, {}):
            cyclic = self._cyclic_nodes()
            if cyclic:
                del problems[first_edge_problem:]
                self._parent.clear()
                self._children.clear()
                self._check_edges(problems, cyclic)
        if problems:
            raise SceneGraphError(problems)
        memo, parent, room_layer, object_layer = self._room, self._parent, Layer.ROOM, Layer.OBJECT
        for node in self.nodes:
            if node.layer is not object_layer:
                continue
            nid = node.id
            up = parent.get(nid)
            if up is not None and by_id[up].layer is room_layer:  # the common case, inlined
                memo[nid] = up
            elif self.room_of(nid) is None:
                self.warnings.append(
                    f"object {nid!r} has no room ancestor; it is treated as lying in the building"
                )

    def _check_edges(self, problems: list[Problem], cyclic: Mapping[str, list[str]]) -> bool:
        """Validate every edge in order, filling `_parent`/`_children` from the good ones.

        `cyclic` is `_cyclic_nodes()` (or empty). Returns whether a `contains` edge failed the
        layer-order check (the precondition for a cycle).
        """
        by_id, parent, children = self._by_id, self._parent, self._children
        seen_edges: set[tuple[str, str, Relation]] = set()
        climbed = False
        contains, adjacent = Relation.CONTAINS, Relation.ADJACENT
        for j, e in enumerate(self.edges):
            source, target, relation = e.source, e.target, e.relation
            src, dst = by_id.get(source), by_id.get(target)
            if src is None or dst is None:
                missing = [n for n in (source, target) if n not in by_id]
                problems.append(
                    Problem(
                        ("edges", j),
                        f"{_tag(e)} refers to unknown node(s) {', '.join(map(repr, missing))}",
                    )
                )
                continue
            if source == target:
                problems.append(Problem(("edges", j), f"{_tag(e)} is a self-loop"))
                continue
            key = (source, target, relation)
            if key in seen_edges:
                problems.append(Problem(("edges", j), f"{_tag(e)} is a duplicate edge"))
                continue
            seen_edges.add(key)
            if relation is contains and cyclic and source in cyclic and target in cyclic:
                problems.append(
                    Problem(
                        ("edges", j),
                        f"{_tag(e)} is part of a containment cycle among {sorted(cyclic[source])}",
                    )
                )
                continue
            if relation is adjacent:
                if src.layer != dst.layer or src.layer not in (Layer.ROOM, Layer.PLACE):
                    problems.append(
                        Problem(
                            ("edges", j),
                            f"{_tag(e)}: adjacent edges must join two rooms or two places, "
                            f"got {src.layer.value} and {dst.layer.value}",
                        )
                    )
                continue
            if LAYER_RANK[dst.layer] <= LAYER_RANK[src.layer]:
                climbed = True
                problems.append(
                    Problem(
                        ("edges", j),
                        f"{_tag(e)}: a {dst.layer.value} cannot be inside a {src.layer.value} "
                        "(child layer above or equal to its parent)",
                    )
                )
                continue
            if target in parent:
                problems.append(
                    Problem(
                        ("edges", j),
                        f"node {target!r} has two parents: {parent[target]!r} and {source!r}",
                    )
                )
                continue
            parent[target] = source
            kids = children.get(source)
            if kids is None:
                children[source] = [target]
            else:
                kids.append(target)
        return climbed

    def _cyclic_nodes(self) -> dict[str, list[str]]:
        """Map each node on a `contains` cycle to the (sorted) members of its cycle.

        A cycle's members are the nodes of a strongly connected component of more than one
        node in the graph of `contains` edges between known, distinct nodes.
        """
        by_id = self._by_id
        succ: dict[str, list[str]] = {}
        for e in self.edges:
            if (
                e.relation is Relation.CONTAINS
                and e.source != e.target
                and e.source in by_id
                and e.target in by_id
            ):
                succ.setdefault(e.source, []).append(e.target)
        out: dict[str, list[str]] = {}
        for comp in _strongly_connected(succ):
            if len(comp) > 1:
                members = sorted(comp)
                for n in comp:
                    out[n] = members
        return out

    # ------------------------------------------------------------------- queries
    def __len__(self) -> int:
        return len(self.nodes)

    def __iter__(self) -> Iterator[Node]:
        return iter(self.nodes)

    def __contains__(self, node_id: object) -> bool:
        return node_id in self._by_id

    def node(self, node_id: str) -> Node:
        """The node with this id; KeyError if absent."""
        return self._by_id[node_id]

    def parent(self, node_id: str) -> str | None:
        """The `contains` parent of a node, or None."""
        return self._parent.get(node_id)

    def children(self, node_id: str) -> list[str]:
        """The `contains` children of a node, in edge order."""
        return list(self._children.get(node_id, ()))

    def ancestor(self, node_id: str, layer: Layer) -> str | None:
        """The nearest `contains` ancestor in `layer`, or None."""
        cur = self._parent.get(node_id)
        while cur is not None:
            if self._by_id[cur].layer is layer:
                return cur
            cur = self._parent.get(cur)
        return None

    def room_of(self, node_id: str) -> str | None:
        """The room an object (or place) lies in, following place → room if needed.

        Equal to `ancestor(node_id, Layer.ROOM)`; answers are memoized along the walked path.
        """
        memo = self._room
        if node_id in memo:
            return memo[node_id]
        if node_id not in self._by_id:
            return None
        by_id, parent = self._by_id, self._parent
        path: list[str] = []
        cur: str | None = node_id
        room: str | None = None
        while cur is not None:
            if cur in memo:
                room = memo[cur]
                break
            path.append(cur)
            up = parent.get(cur)
            if up is not None and by_id[up].layer is Layer.ROOM:
                room = up
                break
            cur = up
        for n in path:  # every node on the path lies below `room` (or none) by the same walk
            memo[n] = room
        return room

    def nodes_in(self, layer: Layer) -> list[Node]:
        """All nodes of one layer, in input order."""
        return [n for n in self.nodes if n.layer is layer]

    def objects_in_room(self, room_id: str) -> list[str]:
        """Object ids whose room ancestor is `room_id`, in input order."""
        return [
            n.id for n in self.nodes if n.layer is Layer.OBJECT and self.room_of(n.id) == room_id
        ]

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
    def from_dict(cls, data: Mapping[str, Any]) -> SceneGraph:
        """Parse the JSON form `{"nodes": [...], "edges": [...]}`, collecting every problem."""
        problems: list[Problem] = []
        if not isinstance(data, Mapping):
            raise SceneGraphError([Problem((), "scene graph must be a JSON object")])
        raw_nodes = data.get("nodes")
        raw_edges = data.get("edges", [])
        if not isinstance(raw_nodes, list):
            problems.append(Problem(("nodes",), "'nodes' must be a list"))
            raw_nodes = []
        if not isinstance(raw_edges, list):
            problems.append(Problem(("edges",), "'edges' must be a list"))
            raw_edges = []
        # A parse returns None only after recording a problem, so on success no entry is None.
        nodes = [_parse_node(i, raw, problems) for i, raw in enumerate(raw_nodes)]
        edges = [_parse_edge(j, raw, problems) for j, raw in enumerate(raw_edges)]
        if problems:
            problems.extend(_structural_problems(raw_nodes, nodes, edges))
            raise SceneGraphError(problems)
        metadata = data.get("metadata")
        return cls(
            cast("list[Node]", nodes),
            cast("list[Edge]", edges),
            metadata if isinstance(metadata, Mapping) else None,
        )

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

    # ------------------------------------------------------------------ networkx
    def to_networkx(self) -> nx.DiGraph:
        """A DiGraph with node attributes layer/label/position/raw_label/metadata, edge `relation`."""
        import networkx as nx

        g = nx.DiGraph(**self.metadata)
        for n in self.nodes:
            g.add_node(
                n.id,
                layer=n.layer.value,
                label=n.label,
                position=list(n.position) if n.position is not None else None,
                raw_label=n.raw_label,
                metadata=dict(n.metadata),
            )
        for e in self.edges:
            g.add_edge(e.source, e.target, relation=e.relation.value)
        return g

    @classmethod
    def from_networkx(cls, g: nx.DiGraph) -> SceneGraph:
        """Inverse of `to_networkx`. Node ids are converted to strings."""
        nodes = []
        for nid, attrs in g.nodes(data=True):
            d = {"id": str(nid), **{k: v for k, v in attrs.items() if v is not None}}
            nodes.append(d)
        edges = [
            {"source": str(u), "target": str(v), "relation": a.get("relation", "contains")}
            for u, v, a in g.edges(data=True)
        ]
        return cls.from_dict({"nodes": nodes, "edges": edges, "metadata": dict(g.graph)})


def _tag(e: Edge) -> str:
    """How validation messages name an edge."""
    return f"edge {e.source!r} -> {e.target!r} ({e.relation.value})"


def _strongly_connected(succ: Mapping[str, list[str]]) -> Iterator[list[str]]:
    """Strongly connected components of a digraph given as successor lists (iterative Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    for root in succ:
        if root in index:
            continue
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        work: list[tuple[str, Iterator[str]]] = [(root, iter(succ.get(root, ())))]
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(succ.get(w, ()))))
                    break
                if w in on_stack and index[w] < low[v]:
                    low[v] = index[w]
            else:
                work.pop()
                if work and low[v] < low[work[-1][0]]:
                    low[work[-1][0]] = low[v]
                if low[v] == index[v]:
                    comp: list[str] = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    yield comp


def _number(v: Any) -> bool:
    """A JSON number (bool excluded: `type(True)` is bool)."""
    return type(v) is float or type(v) is int


def _structural_problems(
    raw_nodes: list[Any], nodes: list[Node | None], edges: list[Edge | None]
) -> list[Problem]:
    """Graph-level problems among the nodes and edges that did parse, in input positions.

    Lets one error list both a malformed field and, say, an edge to an unknown node. Edges that
    touch a node which failed to parse are left out: their node is already reported.
    """
    failed_ids = {
        raw.get("id")
        for raw, node in zip(raw_nodes, nodes, strict=True)
        if node is None and isinstance(raw, Mapping) and isinstance(raw.get("id"), str)
    }
    node_pos = [i for i, n in enumerate(nodes) if n is not None]
    edge_pos = [
        j
        for j, e in enumerate(edges)
        if e is not None and e.source not in failed_ids and e.target not in failed_ids
    ]
    if not node_pos:
        return []
    try:
        SceneGraph(
            [cast(Node, nodes[i]) for i in node_pos], [cast(Edge, edges[j]) for j in edge_pos]
        )
    except SceneGraphError as exc:
        out = []
        for p in exc.problems:
            loc = p.loc
            if len(loc) >= 2 and isinstance(loc[1], int):
                pos = node_pos if loc[0] == "nodes" else edge_pos
                loc = (loc[0], pos[loc[1]], *loc[2:])
            out.append(Problem(loc, p.msg))
        return out
    return []


def _parse_node(i: int, raw: Any, problems: list[Problem]) -> Node | None:
    """Parse one node. Well-formed JSON nodes take a fast path; anything else is checked in full."""
    if type(raw) is dict:
        nid, layer_raw, label = raw.get("id"), raw.get("layer"), raw.get("label")
        position, raw_label = raw.get("position"), raw.get("raw_label")
        metadata = raw.get("metadata", _EMPTY)
        layer = _LAYER_OF.get(layer_raw) if type(layer_raw) is str else None
        if (
            layer is not None
            and type(nid) is str
            and nid
            and type(label) is str
            and label.strip()
            and (raw_label is None or type(raw_label) is str)
            and type(metadata) is dict
        ):
            if position is None:
                return _make_node(nid, layer, label, None, raw_label, dict(metadata))
            if type(position) is list and len(position) == 3:
                x, y, z = position
                if type(x) is float and type(y) is float and type(z) is float:  # usual JSON
                    return _make_node(nid, layer, label, (x, y, z), raw_label, dict(metadata))
                if _number(x) and _number(y) and _number(z):
                    pos = (float(x), float(y), float(z))
                    return _make_node(nid, layer, label, pos, raw_label, dict(metadata))
    return _parse_node_checked(i, raw, problems)


def _parse_edge(j: int, raw: Any, problems: list[Problem]) -> Edge | None:
    """Parse one edge. Well-formed JSON edges take a fast path; anything else is checked in full."""
    if type(raw) is dict:
        source, target = raw.get("source"), raw.get("target")
        rel_raw = raw.get("relation", "contains")
        relation = _RELATION_OF.get(rel_raw) if type(rel_raw) is str else None
        if (
            relation is not None
            and type(source) is str
            and source
            and type(target) is str
            and target
        ):
            return _make_edge(source, target, relation)
    return _parse_edge_checked(j, raw, problems)


def _parse_node_checked(i: int, raw: Any, problems: list[Problem]) -> Node | None:
    """Parse one node, appending a Problem for every field that is wrong."""
    if not isinstance(raw, Mapping):
        problems.append(Problem(("nodes", i), "node must be an object"))
        return None
    nid = raw.get("id")
    where: str | int = nid if isinstance(nid, str) and nid else i
    ok = True
    if not isinstance(nid, str) or not nid:
        problems.append(Problem(("nodes", i, "id"), "id must be a non-empty string"))
        ok = False
    layer_raw = raw.get("layer")
    layer: Layer | None = None
    try:
        if not isinstance(layer_raw, str):
            raise ValueError(layer_raw)
        layer = Layer(layer_raw)
    except ValueError:
        problems.append(
            Problem(
                ("nodes", where, "layer"),
                f"unknown layer {layer_raw!r}; expected one of {[v.value for v in Layer]}",
            )
        )
        ok = False
    label = raw.get("label")
    if not isinstance(label, str) or not label.strip():
        problems.append(Problem(("nodes", where, "label"), "label must be a non-empty string"))
        ok = False
    position = raw.get("position")
    pos: Position | None = None
    if position is not None:
        if (
            not isinstance(position, list | tuple)
            or len(position) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in position)
        ):
            problems.append(
                Problem(("nodes", where, "position"), "position must be 3 numbers [x, y, z]")
            )
            ok = False
        else:
            pos = (float(position[0]), float(position[1]), float(position[2]))
    raw_label = raw.get("raw_label")
    if raw_label is not None and not isinstance(raw_label, str):
        problems.append(Problem(("nodes", where, "raw_label"), "raw_label must be a string"))
        ok = False
    metadata = raw.get("metadata", {})
    if not isinstance(metadata, Mapping):
        problems.append(Problem(("nodes", where, "metadata"), "metadata must be an object"))
        ok = False
    if not ok or layer is None:
        return None
    return Node(str(nid), layer, str(label), pos, raw_label, dict(metadata))


def _parse_edge_checked(j: int, raw: Any, problems: list[Problem]) -> Edge | None:
    """Parse one edge, appending a Problem for every field that is wrong."""
    if not isinstance(raw, Mapping):
        problems.append(Problem(("edges", j), "edge must be an object"))
        return None
    ok = True
    for key in ("source", "target"):
        if not isinstance(raw.get(key), str) or not raw.get(key):
            problems.append(Problem(("edges", j, key), f"{key} must be a non-empty string"))
            ok = False
    rel_raw = raw.get("relation", "contains")
    try:
        relation = Relation(rel_raw)
    except ValueError:
        problems.append(
            Problem(
                ("edges", j, "relation"),
                f"unknown relation {rel_raw!r}; expected one of {[v.value for v in Relation]}",
            )
        )
        return None
    if not ok:
        return None
    return Edge(raw["source"], raw["target"], relation)
