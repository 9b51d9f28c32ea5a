"""SceneGraph → integer arrays the network reads: label indices, room types and `contains` edges."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import LabelSource, RawMapping
from model.taxonomy.room_types import MAX_TYPES_PER_ROOM, RoomTypes, load_room_types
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
    # int64 [N]: room-type index (model.taxonomy.room_types) of room rows; -1: none or not a room
    room_label: np.ndarray | None = None
    # int64 [N, MAX_TYPES_PER_ROOM - 1]: a composite room's further types (-1 pad), read only
    # where room_label >= 0; None: no room has a composite type
    room_label_extra: np.ndarray | None = None
    # float32 [N, A]: room rows' truth (1: an object of the category affords it); 0 elsewhere
    room_target: np.ndarray | None = None
    # bool [N, A]: where the room truth is known: room rows, less (room, output) pairs that are 0
    # but hold an object of the output's category whose sub-category is not annotated
    has_room_target: np.ndarray | None = None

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


_Resolved = tuple[int, int, str | None, tuple[float, ...] | None]
# Layer codes for the array work below.
_BUILDING, _ROOM, _OBJECT = 0, 1, 2
_CODE = {Layer.BUILDING: _BUILDING, Layer.ROOM: _ROOM, Layer.OBJECT: _OBJECT}


def encode_graph(
    graph: SceneGraph,
    taxonomy: Taxonomy,
    mapping: RawMapping,
    with_targets: bool = False,
    room_types: RoomTypes | None = None,
) -> EncodedGraph:
    """Encode a graph. With `with_targets`, ground truth comes from each object's `raw_label`."""
    place = Layer.PLACE
    kept = [node for node in graph.nodes if node.layer is not place]  # one row each
    node_ids = [node.id for node in kept]
    n = len(node_ids)
    row = {nid: i for i, nid in enumerate(node_ids)}
    code_of = _CODE
    layer = np.fromiter((code_of[node.layer] for node in kept), dtype=np.int8, count=n)  # [N]
    is_object = layer == _OBJECT  # [N]

    # Labels: objects resolve once per distinct (label, raw_label) in this call; buildings
    # and rooms take their structural label.
    key_id: dict[tuple[str, str | None], int] = {}
    key_of = np.fromiter(
        (key_id.setdefault((node.label, node.raw_label), len(key_id)) for node in kept),
        dtype=np.int64,
        count=n,
    )  # [N]: index into `keys`
    keys = list(key_id)
    used = np.zeros(len(keys), dtype=bool)
    used[key_of[is_object]] = True
    index = taxonomy.label_index()
    cat_index = {name: i for i, name in enumerate(taxonomy.categories)}
    resolved: dict[int, _Resolved] = {
        k: _encode_object(*keys[k], taxonomy, mapping, index, cat_index, with_targets)
        for k in np.flatnonzero(used).tolist()
    }
    key_label = np.zeros(len(keys), dtype=np.int64)  # [K]
    key_cat = np.full(len(keys), -1, dtype=np.int64)  # [K]
    for k, hit in resolved.items():
        key_label[k], key_cat[k] = hit[0], hit[1]
    labels = np.where(is_object, key_label[key_of], -1)  # [N]
    labels[layer == _BUILDING] = index["building"]
    labels[layer == _ROOM] = index["room"]
    category = np.where(is_object, key_cat[key_of], -1)  # [N]
    unknown = [k for k, hit in resolved.items() if hit[2] is not None]
    warnings = []
    if unknown:
        is_unknown = np.zeros(len(keys), dtype=bool)
        is_unknown[unknown] = True
        for i in np.flatnonzero(is_object & is_unknown[key_of]).tolist():
            why = resolved[int(key_of[i])][2]
            warnings.append(
                f"node {node_ids[i]!r}: label {kept[i].label!r} {why}; "
                "it is used as an 'unknown' input node"
            )

    # Structure: each room hangs from its building, each object from its room (or, with no
    # room, its building). The direct parent answers in the usual case; anything else (a
    # place in between, a missing room) is asked of the graph.
    parent_of = graph.parent
    row_of = cast("dict[str | None, int]", row)  # a missing parent (None) is just not a key
    parent = np.fromiter(
        (row_of.get(parent_of(nid), -1) for nid in node_ids), dtype=np.int64, count=n
    )  # [N]: row of the direct parent; -1 for none or a place
    parent_layer = np.where(parent >= 0, layer[parent], -1)  # [N]
    object_in_room = is_object & (parent_layer == _ROOM)  # [N]
    room_in_building = (layer == _ROOM) & (parent_layer == _BUILDING)  # [N]
    room = np.where(object_in_room, parent, -1)  # [N]
    up = np.where(object_in_room | room_in_building, parent, -1)  # [N]: the edge's source
    rest = np.flatnonzero((layer != _BUILDING) & ~object_in_room & ~room_in_building)
    for i in rest.tolist():
        nid = node_ids[i]
        r = graph.room_of(nid) if is_object[i] else None
        if r is not None:
            up[i] = room[i] = row[r]
        else:
            b = graph.ancestor(nid, Layer.BUILDING)
            up[i] = -1 if b is None else row[b]
    has_parent = np.flatnonzero(up >= 0)  # [E] in row order
    types = room_types if room_types is not None else load_room_types()
    is_room = layer == _ROOM  # [N]
    type_of: dict[str, tuple[int, ...]] = {}
    room_label = np.full(n, -1, dtype=np.int64)  # [N]
    extra: np.ndarray | None = None  # [N, MAX_TYPES_PER_ROOM - 1], made at the first composite
    for i in np.flatnonzero(is_room).tolist():
        name = kept[i].label
        t = type_of.get(name)
        if t is None:
            t = type_of[name] = types.indices(name)
        if t:
            room_label[i] = t[0]
        if len(t) > 1:
            if extra is None:
                extra = np.full((n, MAX_TYPES_PER_ROOM - 1), -1, dtype=np.int64)
            extra[i, : len(t) - 1] = t[1:]
    enc = EncodedGraph(
        node_ids=node_ids,
        labels=labels,
        edge_index=np.stack([up[has_parent], has_parent]),
        category=category,
        room=room,
        warnings=warnings,
        room_label=room_label,
        room_label_extra=extra,
    )
    if with_targets:
        slices = list(taxonomy.output_slices.values())
        target = np.zeros((n, taxonomy.num_outputs), dtype=np.float32)
        has = np.zeros(n, dtype=bool)
        for i in np.flatnonzero(is_object).tolist():
            hit = resolved[int(key_of[i])]
            if hit[3] is not None:
                target[i, slices[hit[1]]] = hit[3]
                has[i] = True
        enc.target, enc.has_target = target, has
        enc.room_target, enc.has_room_target = room_truth(
            target, has, room, is_room, category, list(taxonomy.output_slices.values())
        )
    return enc


def room_truth(
    target: np.ndarray,
    has_target: np.ndarray,
    room: np.ndarray,
    is_room: np.ndarray,
    category: np.ndarray,
    slices: Sequence[slice],
) -> tuple[np.ndarray, np.ndarray]:
    """Room truth from target [N, A], has_target [N], room [N] and category [N]: float32 [N, A]
    (1 where a labelled object in the room affords (category, affordance)) and bool [N, A], where
    that truth is known: not on a (room, category) pair with no positive that holds an object of
    the category with no annotated sub-category (it may afford it: no false negatives)."""
    out = np.zeros(target.shape, dtype=np.float32)  # [N, A]
    src = np.flatnonzero(has_target & (room >= 0))  # [M] labelled objects in a room
    if src.size:
        np.maximum.at(out, room[src], (target[src] > 0).astype(np.float32))
    out[~is_room] = 0.0
    cat_of_output = np.zeros(target.shape[1], dtype=np.int64)  # [A]
    for c, sl in enumerate(slices):
        cat_of_output[sl] = c
    unlabelled = np.flatnonzero(~has_target & (room >= 0) & (category >= 0))  # [U]
    holds = np.zeros(target.shape, dtype=bool)  # [N, A]: room holds an unlabelled one
    if unlabelled.size:
        per_cat = np.zeros((target.shape[0], int(cat_of_output.max()) + 1), dtype=bool)  # [N, C]
        per_cat[room[unlabelled], category[unlabelled]] = True
        holds = per_cat[:, cat_of_output]
    positive = np.zeros(target.shape, dtype=bool)  # [N, A]: any positive in the category
    for sl in slices:
        positive[:, sl] = (out[:, sl] > 0).any(axis=1, keepdims=True)
    known = is_room[:, None] & ~(holds & ~positive)  # [N, A]
    return out, known
