"""Graph-level checks, one pass over arrays: ids, edge endpoints, parents, layers and cycles."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import repeat
from operator import attrgetter, is_
from typing import Any

import numpy as np

from model.graph.errors import MAX_PROBLEMS, Problem, SceneGraphError
from model.graph.names import normalization_clashes
from model.graph.types import LAYER_RANK, Edge, Layer, Node, Relation
from model.taxonomy.taxonomy import label_key

# Labels that name a layer the model reads (the taxonomy's structural labels), after
# `label_key` normalization; on an object they are a mistake, never a layer change.
RESERVED_LABELS = frozenset({"room", "building"})

_ID = attrgetter("id")
_LABEL_OF = attrgetter("label")
_LAYER = attrgetter("layer")
_SOURCE = attrgetter("source")
_TARGET = attrgetter("target")
_RELATION = attrgetter("relation")
_RANK_OF = LAYER_RANK.get
_ROOM_RANK = LAYER_RANK[Layer.ROOM]
_PLACE_RANK = LAYER_RANK[Layer.PLACE]
_OBJECT_RANK = LAYER_RANK[Layer.OBJECT]
# A `contains` chain goes strictly down the ranks, so it is at most this many edges long.
_MAX_DEPTH = max(LAYER_RANK.values())


@dataclass(frozen=True, slots=True)
class Structure:
    """Row lookups of a valid graph: each id's row, `contains` parent and nearest room (-1: none),
    and the `contains` children in edge order."""

    index: dict[str, int]
    parent: list[int]
    room: list[int]
    child_rows: list[int]
    warnings: list[str]


def tag(e: Edge) -> str:
    """How problem messages name an edge."""
    return f"edge {e.source!r} -> {e.target!r} ({e.relation.value})"


def node_value_problems(nodes: Sequence[Node]) -> list[tuple[int, Problem]]:
    """(node row, problem) for code-built nodes with values the JSON decoder refuses (bad id,
    layer or position)."""
    out: list[tuple[int, Problem]] = []
    for i, node in enumerate(nodes):
        nid = node.id
        if not isinstance(nid, str) or not nid:
            out.append((i, Problem(("nodes", i, "id"), "id must be a non-empty string")))
            continue
        if not isinstance(node.layer, Layer):
            msg = f"unknown layer {node.layer!r}; expected one of {[v.value for v in Layer]}"
            out.append((i, Problem(("nodes", nid, "layer"), msg)))
        pos = node.position
        if pos is None:
            continue
        if len(pos) != 3:
            msg = "position must have 3 values [x, y, z]"
            out.append((i, Problem(("nodes", nid, "position"), msg)))
        elif not all(math.isfinite(v) for v in pos):
            msg = f"position {list(pos)} has NaN or infinite coordinates"
            out.append((i, Problem(("nodes", nid, "position"), msg)))
    return out


def _first_index(ids: list[str], problems: list[tuple[int, Problem]]) -> dict[str, int]:
    """Row of each id's first node; later duplicates are reported, not indexed."""
    try:
        index = dict(zip(ids, range(len(ids)), strict=True))
    except TypeError:  # an unhashable id, built in code and already reported
        index = {}
    if len(index) != len(ids):
        index = {}
        for i, nid in enumerate(ids):
            if not isinstance(nid, str):
                continue
            if nid in index:
                problems.append((i, Problem(("nodes", i, "id"), f"duplicate node id {nid!r}")))
            else:
                index[nid] = i
    for i, first in normalization_clashes(ids, index):
        msg = (
            f"duplicate node id {ids[i]!r}: the same text as node id {ids[first]!r} (row "
            f"{first}) in another Unicode normalization form; ids must differ in more than that"
        )
        problems.append((i, Problem(("nodes", i, "id"), msg)))
    return index


def _cycles(s: np.ndarray, t: np.ndarray, ids: list[str]) -> dict[int, list[str]]:
    """Row → sorted member ids, for every node on a cycle of the (s → t) edges."""
    import networkx as nx

    g: Any = nx.DiGraph()
    g.add_edges_from(zip(s.tolist(), t.tolist(), strict=True))
    out: dict[int, list[str]] = {}
    for comp in nx.strongly_connected_components(g):
        if len(comp) > 1:
            members = sorted(ids[i] for i in comp)
            for i in comp:
                out[i] = members
    return out


def check_structure(
    nodes: Sequence[Node],
    edges: Sequence[Edge],
    problems: list[tuple[int, Problem]] | None = None,
    ids: list[str] | None = None,
) -> Structure:
    """The structure of a graph whose node values are valid, or SceneGraphError."""
    node_problems = list(problems or [])
    n, m = len(nodes), len(edges)
    if ids is None:
        ids = list(map(_ID, nodes))
    index = _first_index(ids, node_problems)
    rank = np.fromiter(map(_RANK_OF, map(_LAYER, nodes), repeat(-1)), dtype=np.int8, count=n)
    s = np.fromiter(map(index.get, map(_SOURCE, edges), repeat(-1)), dtype=np.int64, count=m)
    t = np.fromiter(map(index.get, map(_TARGET, edges), repeat(-1)), dtype=np.int64, count=m)
    contains = np.fromiter(
        map(is_, map(_RELATION, edges), repeat(Relation.CONTAINS)), dtype=bool, count=m
    )
    unknown = (s < 0) | (t < 0)
    s0, t0 = np.where(unknown, n, s), np.where(unknown, n, t)  # row n: a padding row
    rank = np.append(rank, np.int8(-1))  # [n + 1]
    loop = ~unknown & (s == t)
    ok = ~unknown & ~loop
    # Duplicates: an ok edge whose (source, target, relation) an earlier ok edge had.
    key = np.where(ok, (s0 * max(n, 1) + t0) * 2 + contains, -1 - np.arange(m, dtype=np.int64))
    first = np.unique(key, return_index=True)[1]
    duplicate = ok.copy()
    duplicate[first] = False
    live = ok & ~duplicate
    rs, rt = rank[s0], rank[t0]
    climbs = live & contains & (rt <= rs)
    cyclic: dict[int, list[str]] = {}
    on_cycle = np.zeros(m, dtype=bool)
    if climbs.any():
        known = ~unknown & ~loop & contains
        cyclic = _cycles(s[known], t[known], ids)
        if cyclic:
            in_cycle = np.zeros(n + 1, dtype=bool)
            in_cycle[list(cyclic)] = True
            on_cycle = live & contains & in_cycle[s0] & in_cycle[t0]
            climbs &= ~on_cycle
    adjacent = live & ~contains
    bad_adjacent = adjacent & ((rs != rt) | ((rs != _ROOM_RANK) & (rs != _PLACE_RANK)))
    down = live & contains & ~on_cycle & ~climbs
    # At most one parent: the first downward edge into a node wins.
    down_rows = np.flatnonzero(down)
    second = np.zeros(m, dtype=bool)
    if down_rows.size:
        firsts = np.unique(t[down_rows], return_index=True)[1]
        second[down_rows] = True
        second[down_rows[firsts]] = False
    reasons = (unknown, loop, duplicate, on_cycle, bad_adjacent, climbs, second)
    if n == 0 or node_problems or any(r.any() for r in reasons):
        node_problems.sort(key=lambda p: p[0])
        out = [p for _, p in node_problems]
        if n == 0:
            out.insert(0, Problem(("nodes",), "graph is empty: at least one node is required"))
        # The reasons are disjoint: each bad edge has one. Messages are built for the first
        # ones only (an error lists at most MAX_PROBLEMS); the rest are counted.
        stacked = np.vstack(reasons)  # [7, m]
        bad = np.flatnonzero(stacked.any(axis=0))
        shown = bad[: max(0, MAX_PROBLEMS - len(out))]
        winner = {int(t[j]): int(s[j]) for j in down_rows[~second[down_rows]].tolist()}
        for j, k in zip(shown.tolist(), stacked[:, shown].argmax(axis=0).tolist(), strict=True):
            e = edges[j]
            msg = _MESSAGES[k](e, nodes, index, ids, winner, cyclic)
            out.append(Problem(("edges", j), msg))
        raise SceneGraphError(out, omitted=len(bad) - len(shown))
    child_rows = t[down_rows]
    parent = np.full(n, -1, dtype=np.int64)
    parent[child_rows] = s[down_rows]
    room, warnings = _rooms(rank[:n], parent, ids)
    warnings += reserved_label_warnings(nodes, rank[:n])
    return Structure(index, parent.tolist(), room, child_rows.tolist(), warnings)


def reserved_label_warnings(nodes: Sequence[Node], rank: np.ndarray) -> list[str]:
    """A warning per object labelled with a layer word (`room`, `BUILDING`): the label makes no
    room or building. `rank` [N]: each node's rank."""
    reserved = {x for x in set(map(_LABEL_OF, nodes)) if label_key(x) in RESERVED_LABELS}
    if not reserved:
        return []
    out = []
    for i in np.flatnonzero(rank == _OBJECT_RANK).tolist():
        node = nodes[i]
        if node.label in reserved:
            out.append(
                f"object {node.id!r} is labelled {node.label!r}, a word reserved for the "
                f"{label_key(node.label)} layer: it stays an object, classified by its raw_label "
                "when that names a class, else as unknown"
            )
    return out


def _unknown(e: Edge, nodes: Sequence[Node], index: dict[str, int], *_: Any) -> str:
    missing = [x for x in (e.source, e.target) if x not in index]
    return f"{tag(e)} refers to unknown node(s) {', '.join(map(repr, missing))}"


def _loop(e: Edge, *_: Any) -> str:
    return f"{tag(e)} is a self-loop"


def _duplicate(e: Edge, *_: Any) -> str:
    return f"{tag(e)} is a duplicate edge"


def _on_cycle(
    e: Edge,
    nodes: Sequence[Node],
    index: dict[str, int],
    ids: list[str],
    winner: dict[int, int],
    cyclic: dict[int, list[str]],
) -> str:
    return f"{tag(e)} is part of a containment cycle among {cyclic[index[e.source]]}"


def _bad_adjacent(e: Edge, nodes: Sequence[Node], index: dict[str, int], *_: Any) -> str:
    src, dst = nodes[index[e.source]].layer, nodes[index[e.target]].layer
    return (
        f"{tag(e)}: adjacent edges must join two rooms or two places, "
        f"got {src.value} and {dst.value}"
    )


def _climbs(e: Edge, nodes: Sequence[Node], index: dict[str, int], *_: Any) -> str:
    src, dst = nodes[index[e.source]].layer, nodes[index[e.target]].layer
    return (
        f"{tag(e)}: a {dst.value} cannot be inside a {src.value} "
        "(child layer above or equal to its parent)"
    )


def _second_parent(
    e: Edge,
    nodes: Sequence[Node],
    index: dict[str, int],
    ids: list[str],
    winner: dict[int, int],
    *_: Any,
) -> str:
    first = ids[winner[index[e.target]]]
    return f"node {e.target!r} has two parents: {first!r} and {e.source!r}"


# One message per reason, in the order of `reasons` in `check_structure`.
_MESSAGES = (_unknown, _loop, _duplicate, _on_cycle, _bad_adjacent, _climbs, _second_parent)


def _rooms(rank: np.ndarray, parent: np.ndarray, ids: list[str]) -> tuple[list[int], list[str]]:
    """Row of each node's nearest room ancestor (-1: none), and a warning per object without one."""
    room = np.full(len(ids), -1, dtype=np.int64)
    cur = parent
    for _ in range(_MAX_DEPTH):
        has = cur >= 0
        if not has.any():
            break
        safe = np.where(has, cur, 0)
        found = has & (rank[safe] == _ROOM_RANK)
        room = np.where(found, cur, room)
        cur = np.where(has & ~found, parent[safe], -1)
    lost = np.flatnonzero((rank == _OBJECT_RANK) & (room < 0)).tolist()
    warnings = [
        f"object {ids[i]!r} has no room ancestor; it is treated as lying in the building"
        for i in lost
    ]
    return room.tolist(), warnings
