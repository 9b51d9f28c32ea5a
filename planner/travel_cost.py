"""Travel cost over a scene graph: from a start to rooms, places and objects, and between rooms.

Three modes, chosen from the graph (`CostMode`):

- `shortest_path`: the graph has `adjacent` edges (room–room and/or place–place). The
  navigation graph holds rooms and places; its edges are the `adjacent` edges plus a link from
  each place to its room. Edge weight = Euclidean distance between the two nodes' positions;
  costs are networkx Dijkstra shortest paths. A room in another component is unreachable.
- `straight_line`: no `adjacent` edges. Start → room is the Euclidean distance to the room
  position, room → room likewise.
- `hop_count`: some room (or, in `shortest_path`, place) has no position even after the
  centroid fill below. Every edge counts 1: the same navigation graph, or without `adjacent`
  edges the containment tree (rooms joined through their building). A warning says so.

A room (place) without a position gets the centroid of its positioned objects, with a warning.
An object is reached through its place (in `shortest_path` mode, if its parent is a place) or
its room, plus the straight leg from there to the object's position (0 if it has none). A start
position attaches to the nearest room or place (`shortest_path`) or is used directly
(`straight_line`); `hop_count` cannot place a position and needs a start node id. `path` gives
the nodes a leg travels through, so that a drawing follows the route the costs measure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import networkx as nx
import numpy as np

from model.graph.scene_graph import Layer, Position, Relation, SceneGraph
from planner.errors import StartError


class CostMode(StrEnum):
    """How travel cost is measured (see the module docstring)."""

    SHORTEST_PATH = "shortest_path"
    STRAIGHT_LINE = "straight_line"
    HOP_COUNT = "hop_count"


@dataclass(frozen=True, slots=True)
class StartPosition:
    """Start at a point [x, y, z] in the graph's frame; StartError unless 3 finite numbers."""

    position: tuple[float, float, float]

    def __post_init__(self) -> None:
        p = self.position
        ok = (
            isinstance(p, list | tuple)
            and len(p) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in p)
            and all(math.isfinite(v) for v in p)
        )
        if not ok:
            raise StartError(f"start position must be 3 finite numbers [x, y, z], got {p!r}")
        object.__setattr__(self, "position", (float(p[0]), float(p[1]), float(p[2])))


@dataclass(frozen=True, slots=True)
class StartNode:
    """Start at a room or place node."""

    node_id: str


Start = StartPosition | StartNode


def _dist(a: Position, b: Position) -> float:
    return math.dist(a, b)


def _centroid(points: list[Position]) -> Position:
    arr = np.asarray(points, dtype=np.float64)  # [k, 3]
    c = arr.mean(axis=0)
    return (float(c[0]), float(c[1]), float(c[2]))


def _few(ids: list[str], k: int = 8) -> str:
    shown = ", ".join(repr(i) for i in ids[:k])
    return shown + (f" and {len(ids) - k} more" if len(ids) > k else "")


class TravelCosts:
    """Travel costs over one scene graph; `warnings` lists the fallbacks taken."""

    def __init__(self, graph: SceneGraph):
        self.graph = graph
        self.warnings: list[str] = []
        self.positions: dict[str, Position] = {
            n.id: n.position for n in graph.nodes if n.position is not None
        }
        self._fill_centroids()
        adjacency = graph.adjacent_edges()
        rooms = [n.id for n in graph.nodes_in(Layer.ROOM)]
        places = [n.id for n in graph.nodes_in(Layer.PLACE)]
        if adjacency:
            self.mode = CostMode.SHORTEST_PATH
            required = rooms + places
        else:
            self.mode = CostMode.STRAIGHT_LINE
            required = rooms
        missing = [i for i in required if i not in self.positions]
        self._nav: nx.Graph | None = None
        if missing:
            self.mode = CostMode.HOP_COUNT
            self.warnings.append(
                f"no position for {_few(missing)} (and no positioned objects to take a centroid "
                "from): travel cost falls back to hop counts, every edge counting 1"
            )
            self._nav = self._hop_graph(bool(adjacency))
        elif self.mode is CostMode.SHORTEST_PATH:
            self._nav = self._metric_graph()

    # ------------------------------------------------------------------ building
    def _fill_centroids(self) -> None:
        g = self.graph
        for layer in (Layer.ROOM, Layer.PLACE):
            for node in g.nodes_in(layer):
                if node.id in self.positions:
                    continue
                if layer is Layer.ROOM:
                    objs = g.objects_in_room(node.id)
                else:
                    objs = [c for c in g.children(node.id) if g.node(c).layer is Layer.OBJECT]
                pts = [self.positions[o] for o in objs if o in self.positions]
                if pts:
                    self.positions[node.id] = _centroid(pts)
                    self.warnings.append(
                        f"{layer.value} {node.id!r} has no position: using the centroid of its "
                        f"{len(pts)} positioned object(s)"
                    )

    def _nav_edges(self) -> list[tuple[str, str]]:
        g = self.graph
        edges = [(e.source, e.target) for e in g.adjacent_edges()]
        for place in g.nodes_in(Layer.PLACE):
            room = g.room_of(place.id)
            if room is not None:
                edges.append((room, place.id))
        return edges

    def _metric_graph(self) -> nx.Graph:
        nav = nx.Graph()
        nav.add_nodes_from(n.id for n in self.graph.nodes if n.layer in (Layer.ROOM, Layer.PLACE))
        for u, v in self._nav_edges():
            nav.add_edge(u, v, weight=_dist(self.positions[u], self.positions[v]))
        return nav

    def _hop_graph(self, adjacency: bool) -> nx.Graph:
        nav = nx.Graph()
        g = self.graph
        nav.add_nodes_from(n.id for n in g.nodes if n.layer in (Layer.ROOM, Layer.PLACE))
        if adjacency:
            nav.add_edges_from(self._nav_edges(), weight=1.0)
        else:
            for e in g.edges:
                if e.relation is Relation.CONTAINS and g.node(e.target).layer is not Layer.OBJECT:
                    nav.add_edge(e.source, e.target, weight=1.0)
        return nav

    # ------------------------------------------------------------------ start
    def from_start(self, start: Start) -> tuple[dict[str, float], str | None]:
        """Cost from the start to every reachable room and place, and the node it attaches to."""
        if isinstance(start, StartNode):
            return self._from_node(start.node_id)
        if isinstance(start, StartPosition):
            return self._from_position(start.position)
        raise StartError(f"start must be StartPosition or StartNode, got {type(start).__name__}")

    def _from_node(self, node_id: str) -> tuple[dict[str, float], str]:
        g = self.graph
        if not isinstance(node_id, str) or node_id not in g:
            raise StartError(
                f"start node {node_id!r} is not in the graph; give a room or place id",
                str(node_id),
            )
        layer = g.node(node_id).layer
        if layer not in (Layer.ROOM, Layer.PLACE):
            raise StartError(
                f"start node {node_id!r} is in the {layer.value} layer; the start must be a room or a place",
                node_id,
            )
        if self._nav is not None:
            return dict(nx.single_source_dijkstra_path_length(self._nav, node_id)), node_id
        pos = self.positions.get(node_id)
        if pos is None:  # a place with no position in straight-line mode: use its room
            room = g.room_of(node_id)
            if room is None:
                raise StartError(
                    f"start place {node_id!r} has no position and no room to take one from",
                    node_id,
                )
            pos = self.positions[room]
        return self._straight_from(pos), node_id

    def _from_position(self, pos: Position) -> tuple[dict[str, float], str | None]:
        if self.mode is CostMode.HOP_COUNT:
            raise StartError(
                "start is a position but the graph lacks the room/place positions to place it "
                "(hop-count fallback); give a start room or place id instead"
            )
        if self.mode is CostMode.STRAIGHT_LINE:
            return self._straight_from(pos), None
        assert self._nav is not None
        nearest = min(self._nav.nodes, key=lambda n: _dist(pos, self.positions[n]))
        offset = _dist(pos, self.positions[nearest])
        costs = nx.single_source_dijkstra_path_length(self._nav, nearest)
        return {k: v + offset for k, v in costs.items()}, nearest

    def _straight_from(self, pos: Position) -> dict[str, float]:
        return {n.id: _dist(pos, self.positions[n.id]) for n in self.graph.nodes_in(Layer.ROOM)}

    # ------------------------------------------------------------------ rooms, objects
    def between_rooms(self, rooms: list[str]) -> np.ndarray:
        """Symmetric travel-cost matrix [len(rooms), len(rooms)]; inf where unreachable."""
        n = len(rooms)
        out = np.zeros((n, n), dtype=np.float64)  # [n, n]
        if self._nav is None:
            for i in range(n):
                for j in range(i + 1, n):
                    out[i, j] = out[j, i] = _dist(
                        self.positions[rooms[i]], self.positions[rooms[j]]
                    )
            return out
        for i, r in enumerate(rooms):
            lengths = nx.single_source_dijkstra_path_length(self._nav, r)
            out[i] = [lengths.get(t, math.inf) for t in rooms]
        return np.minimum(out, out.T)

    def object_access(self, obj_id: str) -> tuple[str | None, float, bool]:
        """(node the object is reached through, leg cost from it, whether the leg is measured).

        The access node is None if the object lies in no room.
        """
        g = self.graph
        room = g.room_of(obj_id)
        if room is None:
            return None, math.inf, False
        parent = g.parent(obj_id)
        via_place = parent is not None and g.node(parent).layer is Layer.PLACE
        if self.mode is CostMode.HOP_COUNT:
            return (parent if via_place else room), 1.0, True
        access = parent if (via_place and self.mode is CostMode.SHORTEST_PATH) else room
        assert access is not None
        a_pos, o_pos = self.positions.get(access), self.positions.get(obj_id)
        if a_pos is None or o_pos is None:
            return access, 0.0, False
        return access, _dist(a_pos, o_pos), True

    def path(self, source: str | None, target: str) -> tuple[str, ...]:
        """The nodes travelled from `source` to `target` (rooms or places), both ends included.

        A shortest path over the navigation graph (`shortest_path`, `hop_count`: it may pass
        places, rooms or, in `hop_count` without adjacency, the building), else the straight leg
        `(source, target)`. `source` None is a start position used directly: `(target,)`. Empty
        when `target` cannot be reached.
        """
        if source is None or source == target:
            return (target,)
        if self._nav is None:
            return (source, target)
        try:
            _, nodes = nx.bidirectional_dijkstra(self._nav, source, target)
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            return ()
        return tuple(nodes)
