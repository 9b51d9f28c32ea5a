"""Ground truth of success probabilities on encoded graphs, and the partial copies of a full
graph that the estimators observe."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from model.data.augment import augmentation_rng, delete_random_objects
from model.data.encoding import EncodedGraph
from model.taxonomy.taxonomy import Taxonomy


def room_rows(enc: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """int64 [R]: the room rows of `enc`."""
    return np.flatnonzero(enc.labels == taxonomy.label_index()["room"])


def labelled_rows(enc: EncodedGraph) -> np.ndarray:
    """int64 [M]: object rows with ground truth and a category."""
    if enc.has_target is None:
        raise ValueError(f"graph {enc.scene_id!r} has no targets (encode with_targets)")
    return np.flatnonzero(enc.has_target & (enc.category >= 0))


def object_truth(enc: EncodedGraph) -> np.ndarray:
    """float64 [N, A]: 1 where the object's annotation has the affordance."""
    if enc.target is None:
        raise ValueError(f"graph {enc.scene_id!r} has no targets (encode with_targets)")
    return (enc.target > 0).astype(np.float64)


def room_truth(full: EncodedGraph) -> np.ndarray:
    """float64 [N, A] on the room rows of a full graph: 1 where one of its labelled objects
    affords the column's affordance."""
    y = object_truth(full)  # [N, A]
    rows = labelled_rows(full)
    rows = rows[full.room[rows] >= 0]
    out = np.zeros_like(y)
    np.maximum.at(out, full.room[rows], y[rows])
    return out


def room_known(full: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """bool [N, C] on the room rows of a full graph: whether its truth for category c is known
    (`model.data.encoding.room_truth`: no pair of a room holding unannotated objects of c and
    no positive); every room row of a graph encoded without that mask."""
    rooms = np.zeros(full.num_nodes, dtype=bool)
    rooms[room_rows(full, taxonomy)] = True
    starts = [s.start for s in taxonomy.output_slices.values()]
    if full.has_room_target is None or full.has_room_target.ndim != 2:
        return np.repeat(rooms[:, None], len(starts), axis=1)
    return full.has_room_target[:, starts] & rooms[:, None]


def has_candidate(enc: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """bool [N, C]: per room row, whether an object of category c is observed in the room."""
    has = np.zeros((enc.num_nodes, len(taxonomy.categories)), dtype=bool)
    obj = np.flatnonzero((enc.room >= 0) & (enc.category >= 0))
    has[enc.room[obj], enc.category[obj]] = True
    return has


def full_graphs(graphs: Sequence[EncodedGraph]) -> list[EncodedGraph]:
    """One graph per scene: the one with the most nodes (a dataset split's complete graph)."""
    best: dict[str, EncodedGraph] = {}
    for g in graphs:
        if g.scene_id not in best or g.num_nodes > best[g.scene_id].num_nodes:
            best[g.scene_id] = g
    return list(best.values())


def observed(
    full: EncodedGraph, taxonomy: Taxonomy, fraction: float, seed: int, draw: int = 0
) -> EncodedGraph:
    """A partial copy of a full graph: `fraction` of its nodes' worth of objects deleted
    (`model.data.augment`), seeded by (seed, scene, draw); the graph itself for 0."""
    if fraction == 0.0:
        return full
    rng = augmentation_rng(seed, full.scene_id, draw)
    return delete_random_objects(full, taxonomy, fraction, rng)


def rows_by_id(full: EncodedGraph, part: EncodedGraph) -> np.ndarray:
    """int64 [N_part]: the row in `full` of each row of `part` (matched by node id)."""
    index = {nid: i for i, nid in enumerate(full.node_ids)}
    return np.asarray([index[nid] for nid in part.node_ids], dtype=np.int64)
