"""SceneGraph → integer arrays the network reads: one-hot label indices and `contains` edges.

Only building, room and object nodes enter the model. Place nodes (Hydra) are skipped: each
object is linked to its nearest room ancestor (or the building, if it has no room), as in the
building → room → object graphs the model is trained on.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from model.raw_mapping import LabelSource, RawMapping
from model.scene_graph import Layer, SceneGraph
from model.taxonomy import UNKNOWN_LABEL, Taxonomy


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


def resolve_object_class(
    label: str, raw_label: str | None, mapping: RawMapping
) -> tuple[str | None, LabelSource]:
    """The class of an object node: its label, else its raw label, through the raw mapping."""
    res = mapping.resolve(label)
    if res.cls is None and raw_label:
        raw_res = mapping.resolve(raw_label)
        if raw_res.cls is not None:
            return raw_res.cls, raw_res.source
    return res.cls, res.source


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
    node_ids: list[str] = []
    row: dict[str, int] = {}
    labels: list[int] = []
    category: list[int] = []
    warnings: list[str] = []
    targets: list[tuple[int, tuple[float, ...]]] = []
    for node in graph.nodes:
        if node.layer is Layer.PLACE:
            continue
        row[node.id] = len(node_ids)
        node_ids.append(node.id)
        cat = -1
        if node.layer is Layer.BUILDING:
            labels.append(index["building"])
        elif node.layer is Layer.ROOM:
            labels.append(index["room"])
        else:
            cls, source = resolve_object_class(node.label, node.raw_label, mapping)
            if cls is None:
                labels.append(index[UNKNOWN_LABEL])
                why = "maps to no object class" if source is LabelSource.DROPPED else "is unknown"
                warnings.append(
                    f"node {node.id!r}: label {node.label!r} {why}; "
                    "it is used as an 'unknown' input node"
                )
            else:
                labels.append(index[cls])
                c = taxonomy.category_of(cls)
                if c is not None:
                    cat = cat_index[c.name]
                    if with_targets and node.raw_label:
                        gt = mapping.resolve(node.raw_label)
                        if gt.cls == cls and gt.affordance is not None:
                            targets.append((len(node_ids) - 1, gt.affordance))
        category.append(cat)
    n = len(node_ids)
    room = np.full(n, -1, dtype=np.int64)
    src: list[int] = []
    dst: list[int] = []
    for node in graph.nodes:
        if node.id not in row or node.layer is Layer.BUILDING:
            continue
        if node.layer is Layer.ROOM:
            parent = graph.ancestor(node.id, Layer.BUILDING)
        else:
            parent = graph.room_of(node.id)
            if parent is not None:
                room[row[node.id]] = row[parent]
            else:
                parent = graph.ancestor(node.id, Layer.BUILDING)
        if parent is not None:
            src.append(row[parent])
            dst.append(row[node.id])
    enc = EncodedGraph(
        node_ids=node_ids,
        labels=np.asarray(labels, dtype=np.int64),
        edge_index=np.asarray([src, dst], dtype=np.int64).reshape(2, -1),
        category=np.asarray(category, dtype=np.int64),
        room=room,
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
