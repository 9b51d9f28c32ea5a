"""Why an estimate is what it is: leave-one-out deletion of context nodes, in one forward."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from model.data.encoding import EncodedGraph
from model.graph.errors import Problem, SceneGraphError
from model.graph.scene_graph import Layer, SceneGraph
from model.nn.evidence import KnownOutcomes
from model.taxonomy.label_evidence import Evidence, pool, pool_bernoulli
from model.taxonomy.taxonomy import Taxonomy

DEFAULT_TOP_K = 5
DEFAULT_MAX_NODES = 1000
# Rows per batched forward: bounds the memory of one chunk of copies (~40 MB at width 32).
CHUNK_ROWS = 200_000


class _Success(Protocol):
    @property
    def success(self) -> np.ndarray: ...  # float64 [N, A]


class ContextModel(Protocol):
    """What explaining needs of a predictor: its taxonomy and its success estimates."""

    taxonomy: Taxonomy

    @property
    def has_success_head(self) -> bool: ...

    def forward_all(
        self, enc: EncodedGraph, rooms: bool = True, outcomes: KnownOutcomes | None = None
    ) -> _Success: ...


class ExplainLimitError(SceneGraphError):
    """The graph is over the explanation bound; the message gives the numbers and the setting."""

    what = "graph too large to explain"


@dataclass(frozen=True, slots=True)
class ExplainConfig:
    """How much explaining may cost: reasons per estimate and the largest graph explained."""

    top_k: int = DEFAULT_TOP_K
    max_nodes: int = DEFAULT_MAX_NODES

    def __post_init__(self) -> None:
        if self.top_k < 1 or self.max_nodes < 1:
            raise ValueError(f"ExplainConfig needs top_k >= 1 and max_nodes >= 1, got {self}")


@dataclass(frozen=True, slots=True)
class Reason:
    """Deleting `node` would change the estimate by minus `effect` (per affordance)."""

    node: str
    label: str
    effect: dict[str, float]  # estimate with the node − estimate without it
    same: int = 0  # other nodes (same label, same parent) with exactly this effect

    @property
    def size(self) -> float:
        """Total variation distance of the change (0.5 · Σ|effect|)."""
        return 0.5 * sum(abs(v) for v in self.effect.values())

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"node": self.node, "label": self.label, "effect": self.effect}
        if self.same:
            out["same"] = self.same
        return out


@dataclass
class Explanation:
    """The reasons for one node's estimate, largest first."""

    reasons: list[Reason]
    context_nodes: int  # object nodes whose deletion was tried (the node itself excluded)
    label_effect: dict[str, float] | None = None  # pooled − context estimate; None: no label

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "reasons": [r.to_dict() for r in self.reasons],
            "context_nodes": self.context_nodes,
        }
        if self.label_effect is not None:
            out["label_effect"] = self.label_effect
        return out


@dataclass
class Deletions:
    """The deletion groups of an encoded graph: one representative row per group."""

    rows: np.ndarray  # int64 [G]: the representative (first) row of each group
    members: list[np.ndarray]  # per group: int64 rows, ascending
    group_of: np.ndarray  # int64 [N]: group of each row, -1 for non-objects


def deletion_groups(enc: EncodedGraph, is_object: np.ndarray) -> Deletions:
    """Group the object rows by (parent row, label): interchangeable nodes share a group."""
    n = enc.num_nodes
    parent = np.full(n, -1, dtype=np.int64)  # [N]
    parent[enc.edge_index[1]] = enc.edge_index[0]
    rows = np.flatnonzero(is_object)  # [M]
    keys = parent[rows] * (int(enc.labels.max(initial=0)) + 1) + enc.labels[rows]  # [M]
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    group_of = np.full(n, -1, dtype=np.int64)
    group_of[rows] = inverse
    order = np.argsort(inverse, kind="stable")
    bounds = np.cumsum(np.bincount(inverse, minlength=len(first)))[:-1]
    members = np.split(rows[order], bounds)
    reps = np.asarray([m[0] for m in members], dtype=np.int64)
    return Deletions(reps, members, group_of)


def _copies(enc: EncodedGraph, deleted: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The disjoint union of copies of `enc`, copy c without row deleted[c] (-1: none): labels int64
    [C·N - D], edges int64 [2, E'] and the row of (c, i) as int64 [C, N] (-1: deleted)."""
    n = enc.num_nodes
    c = len(deleted)
    idx = np.arange(n)[None, :]  # [1, N]
    gone = idx == deleted[:, None]  # [C, N]
    keep = ~gone
    pos = np.cumsum(keep.ravel()) - 1  # [C·N]: row in the union, for kept entries
    row = np.where(keep.ravel(), pos, -1).reshape(c, n)  # [C, N]
    labels = np.broadcast_to(enc.labels, (c, n))[keep]  # [C·N - D]
    src, dst = enc.edge_index  # [E] each
    s, d = row[:, src], row[:, dst]  # [C, E]
    ok = (s >= 0) & (d >= 0)
    edges = np.stack([s[ok], d[ok]])  # [2, E']
    return labels, edges, row


def _union_graph(
    enc: EncodedGraph, labels: np.ndarray, edges: np.ndarray, row: np.ndarray
) -> EncodedGraph:
    """The copies' disjoint union as an encoded graph (`_copies`' labels [R'], edges [2, E'] and
    rows [C, N]); only objects are ever deleted, so every kept object keeps its room."""
    keep = row >= 0  # [C, N]
    c = len(row)
    room = np.where(enc.room >= 0, row[:, np.maximum(enc.room, 0)], -1)  # [C, N]
    room_label = extra = None
    if enc.room_label is not None:
        room_label = np.broadcast_to(enc.room_label, (c, enc.num_nodes))[keep]
    if enc.room_label_extra is not None:
        wide = enc.room_label_extra.shape[1]
        extra = np.broadcast_to(enc.room_label_extra, (c, enc.num_nodes, wide))[keep]
    return EncodedGraph(
        node_ids=[""] * len(labels),
        labels=labels,
        edge_index=edges,
        category=np.broadcast_to(enc.category, (c, enc.num_nodes))[keep],
        room=room[keep],
        room_label=room_label,
        room_label_extra=extra,
    )


def _context_probs(
    model: ContextModel,
    enc: EncodedGraph,
    deleted: np.ndarray,
    targets: np.ndarray,
    outcomes: KnownOutcomes | None,
) -> np.ndarray:
    """float64 [C, K, A]: the target rows' success estimates in each copy (v1: distributions),
    each copy knowing the `outcomes` (bool [N, A] each) of the rows it keeps; `targets` int64
    [C, K] gives each target's row in each copy."""
    labels, edges, row = _copies(enc, deleted)
    c = np.arange(len(deleted))[:, None]  # [C, 1]
    # A lone target deleted by its own copy has no row: read row 0, the caller drops it.
    at = np.maximum(row[c, targets], 0).ravel()  # [C·K]: rows of the union
    known = None
    if outcomes is not None:
        keep = row >= 0  # [C, N]
        shape = (len(deleted), *outcomes.known.shape)  # [C, N, A]
        known = KnownOutcomes(
            np.broadcast_to(outcomes.known, shape)[keep],
            np.broadcast_to(outcomes.afforded, shape)[keep],
        )  # [R', A] each
    union = _union_graph(enc, labels, edges, row)
    success = model.forward_all(union, rooms=False, outcomes=known).success  # [R', A]
    return success[at].reshape(*targets.shape, -1)  # [C, K, A]


def explain(
    predictor: ContextModel,
    graph: SceneGraph,
    enc: EncodedGraph,
    evidence: Mapping[str, Evidence],
    floor: float,
    config: ExplainConfig,
    focus: str | None = None,
    outcomes: KnownOutcomes | None = None,
) -> dict[str, Explanation]:
    """Leave-one-out reasons for every node with a category, ranked by total variation (or by
    |effect| on `focus`), each copy knowing the `outcomes` of the objects it keeps (bool [N, A]
    each; deleting a known object deletes what it told the others). Raises ExplainLimitError
    over `config.max_nodes` nodes."""
    n = enc.num_nodes
    if n > config.max_nodes:
        raise ExplainLimitError(
            [
                Problem(
                    (),
                    f"explain: the graph has {n} nodes (places not counted); explanations are "
                    f"computed for graphs of up to {config.max_nodes} nodes "
                    "(CECI_EXPLAIN_MAX_NODES): ask without explain, or for a part of the graph",
                    "explain_too_large",
                )
            ]
        )
    targets = np.flatnonzero(enc.category >= 0)  # [K]
    if not targets.size:
        return {}
    ids = enc.node_ids
    node = graph.node
    is_object = np.fromiter(
        (node(i).layer is Layer.OBJECT for i in ids), dtype=bool, count=n
    )  # [N]
    groups = deletion_groups(enc, is_object)
    g = len(groups.rows)
    deleted = np.concatenate([[-1], groups.rows])  # copy 0 deletes nothing
    # twin[c, k]: where copy c reads target k (its twin when c deletes the target itself).
    read = np.broadcast_to(targets, (g + 1, len(targets))).copy()  # [C, K]
    for k, t in enumerate(targets.tolist()):
        grp = int(groups.group_of[t])
        if grp >= 0 and groups.rows[grp] == t:
            members = groups.members[grp]
            # A lone node deleted: its row is gone and it has no twin; it is left out below.
            read[grp + 1, k] = members[1] if len(members) > 1 else t
    probs = np.concatenate(
        [
            _context_probs(predictor, enc, deleted[s], read[s], outcomes)
            for s in _chunks(g + 1, max(1, CHUNK_ROWS // max(n, 1)))
        ]
    )  # [C, K, A]
    return _explanations(
        predictor, graph, enc, targets, groups, probs, evidence, floor, config, focus
    )


def _chunks(total: int, size: int) -> list[slice]:
    return [slice(i, min(i + size, total)) for i in range(0, total, size)]


def _explanations(
    predictor: ContextModel,
    graph: SceneGraph,
    enc: EncodedGraph,
    targets: np.ndarray,
    groups: Deletions,
    probs: np.ndarray,
    evidence: Mapping[str, Evidence],
    floor: float,
    config: ExplainConfig,
    focus: str | None,
) -> dict[str, Explanation]:
    """Turn the copies' estimates [C, K, A] into each target's top-k reasons."""
    out: dict[str, Explanation] = {}
    ids = enc.node_ids
    bernoulli = predictor.has_success_head  # v2: independent success probabilities
    tax = predictor.taxonomy
    categories = [
        (c.affordances, s.start)
        for c, s in zip(tax.categories.values(), tax.output_slices.values(), strict=True)
    ]
    for k, t in enumerate(targets.tolist()):
        names, start = categories[int(enc.category[t])]
        dist = probs[:, k, start : start + len(names)]  # [C, A_c]
        nid = ids[t]
        ev = evidence.get(nid)
        label_effect = None
        if ev is not None:
            ctx0 = dist[0]
            weights = np.full(len(dist), ev.weight)
            if bernoulli:
                dist = pool_bernoulli(dist, np.asarray(ev.vector) > 0, weights, floor)
            else:
                dist = pool(dist, np.asarray(ev.vector), weights, floor)
            label_effect = dict(zip(names, (dist[0] - ctx0).tolist(), strict=True))
        effect = dist[0][None, :] - dist[1:]  # [G, A_c]
        own = int(groups.group_of[t])
        valid = np.ones(len(effect), dtype=bool)  # [G]
        if own >= 0 and len(groups.members[own]) == 1:
            valid[own] = False  # the node alone in its group: nothing like it to delete
        if focus in names:
            size = np.abs(effect[:, names.index(focus)])  # [G]
        else:
            size = 0.5 * np.abs(effect).sum(axis=1)  # [G]
        size[~valid] = -1.0
        top = np.argsort(-size, kind="stable")[: config.top_k]
        reasons = []
        for grp in top.tolist():
            if size[grp] < 0:
                break
            members = groups.members[grp]
            others = [int(m) for m in members if int(m) != t]
            who = others[0]
            reasons.append(
                Reason(
                    ids[who],
                    graph.node(ids[who]).label,
                    dict(zip(names, effect[grp].tolist(), strict=True)),
                    len(others) - 1,
                )
            )
        context = sum(len(m) for m in groups.members) - (1 if own >= 0 else 0)
        out[nid] = Explanation(reasons, context, label_effect)
    return out
