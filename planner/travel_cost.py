"""Travel cost over a scene graph: from a start to rooms, places and objects, and between rooms."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from model.graph.scene_graph import Layer, Position, Relation, SceneGraph
from planner.errors import PlannerError, StartError
from planner.limits import WorkBudget

# Sources per Dijkstra call between budget checks (each call returns [batch, V] costs).
_BATCH = 32


class CostMode(StrEnum):
    """How travel cost is measured: Dijkstra over `adjacent` edges, else straight lines, else
    hop counts where positions are missing."""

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


def _dist(a: Position, b: Position, what: str) -> float:
    d = math.dist(a, b)
    if not math.isfinite(d):
        raise PlannerError(
            f"the distance between {what} overflows: coordinates this large "
            f"({list(a)}, {list(b)}) give no finite travel cost"
        )
    return d


def _norms(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances between points a and b [..., 3] (broadcast), by hypot: no overflow
    in the squares; inf where the difference itself overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        diff = a - b
        out: np.ndarray = np.hypot(np.hypot(diff[..., 0], diff[..., 1]), diff[..., 2])
    return out


def _few(ids: list[str], k: int = 8) -> str:
    shown = ", ".join(repr(i) for i in ids[:k])
    return shown + (f" and {len(ids) - k} more" if len(ids) > k else "")


@dataclass(frozen=True, slots=True)
class _Nav:
    """The navigation graph as a symmetric sparse matrix [V, V] (one entry per edge and
    direction, the smallest weight where an edge repeats)."""

    ids: list[str]
    index: dict[str, int]
    matrix: csr_matrix
    edges: int  # undirected edges

    def lengths(self, sources: list[int]) -> np.ndarray:
        """Shortest-path costs [len(sources), V]; inf where unreachable."""
        out: np.ndarray = dijkstra(self.matrix, directed=True, indices=sources)
        return out.reshape(len(sources), -1)


class TravelCosts:
    """Travel costs over one scene graph; `warnings` lists the fallbacks taken."""

    def __init__(self, graph: SceneGraph, budget: WorkBudget | None = None):
        self.graph = graph
        self.budget = budget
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
        self._nav: _Nav | None = None
        if missing:
            self.mode = CostMode.HOP_COUNT
            self.warnings.append(
                f"no position for {_few(missing)} (and no positioned objects to take a centroid "
                "from): travel cost falls back to hop counts, every edge counting 1"
            )
            self._nav = self._hop_graph(bool(adjacency))
        elif self.mode is CostMode.SHORTEST_PATH:
            self._nav = self._metric_graph()

    @property
    def nav_size(self) -> tuple[int, int]:
        """(nodes, undirected edges) of the navigation graph; (0, 0) in straight-line mode."""
        if self._nav is None:
            return 0, 0
        return len(self._nav.ids), self._nav.edges

    # ------------------------------------------------------------------ building
    def _fill_centroids(self) -> None:
        g = self.graph
        by_room = g.objects_by_room()
        for layer in (Layer.ROOM, Layer.PLACE):
            for node in g.nodes_in(layer):
                if node.id in self.positions:
                    continue
                if layer is Layer.ROOM:
                    objs = by_room.get(node.id, [])
                else:
                    objs = [c for c in g.children(node.id) if g.node(c).layer is Layer.OBJECT]
                pts = [self.positions[o] for o in objs if o in self.positions]
                if pts:
                    c = np.asarray(pts, dtype=np.float64).mean(axis=0)  # [3]: the centroid
                    self.positions[node.id] = (float(c[0]), float(c[1]), float(c[2]))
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

    @staticmethod
    def _sparse(ids: list[str], pairs: list[tuple[str, str]], weights: np.ndarray) -> _Nav:
        index = {nid: i for i, nid in enumerate(ids)}
        n = len(ids)
        u = np.fromiter((index[a] for a, _ in pairs), dtype=np.int64, count=len(pairs))
        v = np.fromiter((index[b] for _, b in pairs), dtype=np.int64, count=len(pairs))
        rows, cols, w = np.concatenate((u, v)), np.concatenate((v, u)), np.tile(weights, 2)
        # One entry per (row, col), the smallest weight: a sparse matrix would add repeats.
        order = np.lexsort((w, cols, rows))
        rows, cols, w = rows[order], cols[order], w[order]
        first = np.ones(len(rows), dtype=bool)
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        matrix = csr_matrix((w[first], (rows[first], cols[first])), shape=(n, n))
        return _Nav(ids, index, matrix, int(first.sum()) // 2)

    def _metric_graph(self) -> _Nav:
        ids = [n.id for n in self.graph.nodes if n.layer in (Layer.ROOM, Layer.PLACE)]
        pairs = self._nav_edges()
        pos = self.positions
        a = np.asarray([pos[x] for x, _ in pairs], dtype=np.float64).reshape(-1, 3)  # [E, 3]
        b = np.asarray([pos[y] for _, y in pairs], dtype=np.float64).reshape(-1, 3)  # [E, 3]
        weights = _norms(a, b)  # [E]
        bad = np.flatnonzero(~np.isfinite(weights))
        if bad.size:
            x, y = pairs[int(bad[0])]
            _dist(pos[x], pos[y], f"{x!r} and {y!r}")  # raises, naming them
        if weights.size and not math.isfinite(float(weights.max()) * (len(ids) + 1)):
            # a path of up to V edges could overflow, and an infinite cost reads as "no path"
            raise PlannerError(
                f"the navigation graph's longest edge is {float(weights.max()):.3g}: over "
                f"{len(ids)} nodes its paths could overflow; coordinates this large give no "
                "finite travel cost"
            )
        return self._sparse(ids, pairs, weights)

    def _hop_graph(self, adjacency: bool) -> _Nav:
        g = self.graph
        ids = [n.id for n in g.nodes if n.layer in (Layer.ROOM, Layer.PLACE)]
        if adjacency:
            pairs = self._nav_edges()
        else:
            pairs = [
                (e.source, e.target)
                for e in g.edges
                if e.relation is Relation.CONTAINS and g.node(e.target).layer is not Layer.OBJECT
            ]
            ids += [n.id for n in g.nodes_in(Layer.BUILDING)]
        return self._sparse(ids, pairs, np.ones(len(pairs)))

    # ------------------------------------------------------------------ start
    def from_start(self, start: Start) -> tuple[dict[str, float], str | None]:
        """Cost from the start to every reachable room and place, and the node it attaches to."""
        if isinstance(start, StartNode):
            return self._from_node(start.node_id)
        if isinstance(start, StartPosition):
            return self._from_position(start.position)
        raise StartError(f"start must be StartPosition or StartNode, got {type(start).__name__}")

    def _reachable(self, source: int, offset: float = 0.0) -> dict[str, float]:
        assert self._nav is not None
        row = self._nav.lengths([source])[0]  # [V]
        found = np.flatnonzero(np.isfinite(row))
        ids = self._nav.ids
        return {ids[i]: float(row[i]) + offset for i in found.tolist()}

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
            return self._reachable(self._nav.index[node_id]), node_id
        pos = self.positions.get(node_id)
        if pos is None:  # a place with no position in straight-line mode: use its room
            room = g.room_of(node_id)
            if room is None:
                raise StartError(
                    f"start place {node_id!r} has no position and no room to take one from",
                    node_id,
                )
            pos = self.positions[room]
        return self._straight_from(pos, f"start node {node_id!r}"), node_id

    def _from_position(self, pos: Position) -> tuple[dict[str, float], str | None]:
        if self.mode is CostMode.HOP_COUNT:
            raise StartError(
                "start is a position but the graph lacks the room/place positions to place it "
                "(hop-count fallback); give a start room or place id instead"
            )
        if self.mode is CostMode.STRAIGHT_LINE:
            return self._straight_from(pos, "the start position"), None
        assert self._nav is not None
        ids = self._nav.ids
        points = np.asarray([self.positions[n] for n in ids], dtype=np.float64)  # [V, 3]
        d = _norms(points, np.asarray(pos))  # [V]
        nearest = ids[int(np.argmin(np.where(np.isfinite(d), d, np.inf)))]
        offset = _dist(pos, self.positions[nearest], f"the start position and {nearest!r}")
        return self._reachable(self._nav.index[nearest], offset), nearest

    def _straight_from(self, pos: Position, what: str) -> dict[str, float]:
        return {
            n.id: _dist(pos, self.positions[n.id], f"{what} and room {n.id!r}")
            for n in self.graph.nodes_in(Layer.ROOM)
        }

    # ------------------------------------------------------------------ rooms, objects
    def between_rooms(self, rooms: list[str]) -> np.ndarray:
        """Symmetric travel-cost matrix [len(rooms), len(rooms)]; inf where unreachable."""
        n = len(rooms)
        if self._nav is None:
            pts = np.asarray([self.positions[r] for r in rooms], dtype=np.float64).reshape(n, 3)
            out = _norms(pts[:, None, :], pts[None, :, :])  # [n, n]
            bad = np.argwhere(~np.isfinite(out))
            if bad.size:
                i, j = (int(k) for k in bad[0])
                _dist(pts[i], pts[j], f"rooms {rooms[i]!r} and {rooms[j]!r}")  # raises
            np.fill_diagonal(out, 0.0)
            return out
        index = self._nav.index
        cols = np.asarray([index[r] for r in rooms], dtype=np.int64)  # [n]
        out = np.empty((n, n), dtype=np.float64)  # [n, n]
        for lo in range(0, n, _BATCH):
            if self.budget is not None:
                self.budget.check()
            batch = cols[lo : lo + _BATCH].tolist()
            out[lo : lo + len(batch)] = self._nav.lengths(batch)[:, cols]
        return np.minimum(out, out.T)

    def object_access(self, obj_id: str) -> tuple[str | None, float, bool]:
        """(node the object is reached through, leg cost from it, whether the leg is measured)."""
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
        return access, _dist(a_pos, o_pos, f"{access!r} and object {obj_id!r}"), True

    def path(self, source: str | None, target: str, within: float = math.inf) -> tuple[str, ...]:
        """The nodes travelled from `source` to `target` (rooms or places), both ends included."""
        if source is None or source == target:
            return (target,)
        nav = self._nav
        if nav is None:
            return (source, target)
        s, t = nav.index.get(source), nav.index.get(target)
        if s is None or t is None:
            return ()
        if self.budget is not None:
            self.budget.check()
        limit = within * (1.0 + 1e-9) + 1e-9  # a margin for the rounding of summed weights
        _, pred = dijkstra(
            nav.matrix, directed=True, indices=s, return_predecessors=True, limit=limit
        )
        if t != s and pred[t] < 0:
            return ()
        nodes = [t]
        while nodes[-1] != s:
            nodes.append(int(pred[nodes[-1]]))
        return tuple(nav.ids[i] for i in reversed(nodes))
