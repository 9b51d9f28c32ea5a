"""SceneGraph → integer arrays the network reads: one-hot label indices and `contains` edges.

Only building, room and object nodes enter the model. Place nodes (Hydra) are skipped: each
object is linked to its nearest room ancestor (or the building, if it has no room), as in the
building → room → object graphs the model is trained on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import LabelSource, RawMapping
from model.taxonomy.taxonomy import UNKNOWN_LABEL, Taxonomy


@dataclass(slots=True)
class EncodedGraph:
    """A scene graph as arrays. Row i of every per-node array is `node_ids[i]`."""

    node_ids: list[str]
    labels: np.ndarray  # int64 [N]: index into taxonomy.input_labels
    edge_index: np.ndarray  # int64 [2, E]: contains edges, parent row → child row
    category: np.ndarray  # int64 [N]: index into taxonomy.categories, -1 if none
    room: np.ndarray  # int64 [N]: row of the containing room for objects, else -1
    target: np.ndarray | None = None  # float32 [N, A]: ground truth; zero rows where none
    has_target: np.ndarray | None = None  # bool [N]
    warnings: list[str] = field(default_factory=list)
    scene_id: str = ""
    # [N] HM3D room-type vote per room row ("" elsewhere); evaluation metadata, never model input
    room_type: list[str] | None = None

    @property
    def num_nodes(self) -> int:
        return len(self.node_ids)


def _encode_object(
    label: str,
    raw_label: str | None,
    taxonomy: Taxonomy,
    mapping: RawMapping,
    index: dict[str, int],
    cat_index: dict[str, int],
    with_targets: bool,
) -> tuple[int, int, str | None, tuple[float, ...] | None]:
    """An object's (input label index, category index or -1, why it is unknown or None,
    ground-truth distribution or None); the truth only with `with_targets`."""
    cls, source = mapping.resolve_object(label, raw_label)
    if cls is None:
        why = "maps to no object class" if source is LabelSource.DROPPED else "is unknown"
        return index[UNKNOWN_LABEL], -1, why, None
    c = taxonomy.category_of(cls)
    if c is None:
        return index[cls], -1, None, None
    truth = None
    if with_targets and raw_label:
        gt = mapping.resolve(raw_label)
        if gt.cls == cls and gt.affordance is not None:
            truth = gt.affordance
    return index[cls], cat_index[c.name], None, truth


def _building_of(graph: SceneGraph, node_id: str, memo: dict[str, str | None]) -> str | None:
    """`graph.ancestor(node_id, Layer.BUILDING)`, memoized along the walked path in `memo`."""
    path: list[str] = []
    cur: str | None = node_id
    found: str | None = None
    while cur is not None:
        if cur in memo:
            found = memo[cur]
            break
        path.append(cur)
        up = graph.parent(cur)
        if up is not None and graph.node(up).layer is Layer.BUILDING:
            found = up
            break
        cur = up
    for n in path:
        memo[n] = found
    return found


def encode_graph(
    graph: SceneGraph,
    taxonomy: Taxonomy,
    mapping: RawMapping,
    with_targets: bool = False,
) -> EncodedGraph:
    """Encode a graph. With `with_targets`, ground truth comes from each object's `raw_label`."""
    index = taxonomy.label_index()
    cat_index = {name: i for i, name in enumerate(taxonomy.categories)}
    slices = list(taxonomy.output_slices.values())
    building_label, room_label = index["building"], index["room"]
    node_ids: list[str] = []
    row: dict[str, int] = {}
    labels: list[int] = []
    category: list[int] = []
    warnings: list[str] = []
    targets: list[tuple[int, tuple[float, ...]]] = []
    # (label, raw_label) → (input label index, category index or -1, why it is unknown or None,
    # ground truth or None): objects sharing labels resolve once per call.
    resolved: dict[tuple[str, str | None], tuple[int, int, str | None, tuple[float, ...] | None]]
    resolved = {}
    for node in graph.nodes:
        layer = node.layer
        if layer is Layer.PLACE:
            continue
        row[node.id] = len(node_ids)
        node_ids.append(node.id)
        if layer is Layer.BUILDING:
            labels.append(building_label)
            category.append(-1)
            continue
        if layer is Layer.ROOM:
            labels.append(room_label)
            category.append(-1)
            continue
        key = (node.label, node.raw_label)
        hit = resolved.get(key)
        if hit is None:
            hit = _encode_object(
                node.label, node.raw_label, taxonomy, mapping, index, cat_index, with_targets
            )
            resolved[key] = hit
        label_i, cat, why, truth = hit
        labels.append(label_i)
        category.append(cat)
        if why is not None:
            warnings.append(
                f"node {node.id!r}: label {node.label!r} {why}; "
                "it is used as an 'unknown' input node"
            )
        if truth is not None:
            targets.append((len(node_ids) - 1, truth))
    n = len(node_ids)
    room = [-1] * n
    src: list[int] = []
    dst: list[int] = []
    building_memo: dict[str, str | None] = {}
    for node in graph.nodes:
        r = row.get(node.id)
        if r is None or node.layer is Layer.BUILDING:
            continue
        if node.layer is Layer.ROOM:
            parent = _building_of(graph, node.id, building_memo)
        else:
            parent = graph.room_of(node.id)
            if parent is not None:
                room[r] = row[parent]
            else:
                parent = _building_of(graph, node.id, building_memo)
        if parent is not None:
            src.append(row[parent])
            dst.append(r)
    enc = EncodedGraph(
        node_ids=node_ids,
        labels=np.asarray(labels, dtype=np.int64),
        edge_index=np.asarray([src, dst], dtype=np.int64).reshape(2, -1),
        category=np.asarray(category, dtype=np.int64),
        room=np.asarray(room, dtype=np.int64).reshape(-1),
        warnings=warnings,
    )
    if with_targets:
        target = np.zeros((n, taxonomy.num_outputs), dtype=np.float32)
        has = np.zeros(n, dtype=bool)
        for i, vec in targets:
            target[i, slices[int(enc.category[i])]] = vec
            has[i] = True
        enc.target, enc.has_target = target, has
    return enc
