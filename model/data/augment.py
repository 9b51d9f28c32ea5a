"""Paper-style augmentation: incomplete copies of an encoded graph with random objects deleted.

`augment_graph` deletes round_half_up(fraction · N) object rows (N counts every node; all objects
when there are fewer); `heavy_augment_graph` deletes half of all objects, whole rooms' objects or
one category's objects in a room. Rooms are never deleted; the kept rows keep their targets.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from model.data.encoding import EncodedGraph
from model.taxonomy.taxonomy import Taxonomy


class AugmentError(ValueError):
    """An augmentation argument is out of range; the message names it and the accepted range."""


def deletion_count(num_nodes: int, num_objects: int, fraction: float) -> int:
    """Objects to delete: `round_half_up(fraction · num_nodes)`, capped at `num_objects`."""
    if not 0.0 <= fraction <= 1.0:
        raise AugmentError(f"drop fraction {fraction!r} must be within [0, 1]")
    if num_objects < 0 or num_nodes < num_objects:
        raise AugmentError(f"num_objects={num_objects} must be within [0, num_nodes={num_nodes}]")
    return min(num_objects, math.floor(fraction * num_nodes + 0.5))


def object_rows(graph: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """Rows whose label is not a structural label (`building`, `room`): the object rows."""
    index = taxonomy.label_index()
    structural = np.asarray([index[s] for s in taxonomy.structural_labels], dtype=np.int64)
    return np.flatnonzero(~np.isin(graph.labels, structural)).astype(np.int64)  # [num_objects]


def drop_rows(graph: EncodedGraph, rows: np.ndarray) -> EncodedGraph:
    """A copy of `graph` without `rows`; edges touching them go, the rest are re-indexed."""
    n = graph.num_nodes
    drop = np.asarray(rows, dtype=np.int64)
    if drop.size and (drop.min() < 0 or drop.max() >= n):
        raise AugmentError(f"rows to drop must be within [0, {n}), got {drop.tolist()}")
    keep = np.ones(n, dtype=bool)  # [N]
    keep[drop] = False
    new_index = np.full(n, -1, dtype=np.int64)  # [N]: old row → new row, -1 if dropped
    new_index[keep] = np.arange(int(keep.sum()), dtype=np.int64)
    src, dst = graph.edge_index  # [E] each
    edge_kept = keep[src] & keep[dst]  # [E]
    edge_index = new_index[graph.edge_index[:, edge_kept]]  # [2, E']
    room = graph.room[keep]  # [N']: old room rows, -1 for none
    room = np.where(room >= 0, new_index[np.maximum(room, 0)], -1)  # [N']: new room rows
    kept_rows = np.flatnonzero(keep)
    return EncodedGraph(
        node_ids=[graph.node_ids[i] for i in kept_rows],
        labels=graph.labels[keep],
        edge_index=edge_index.reshape(2, -1),
        category=graph.category[keep],
        room=room.astype(np.int64),
        target=None if graph.target is None else graph.target[keep],  # [N', A]
        has_target=None if graph.has_target is None else graph.has_target[keep],  # [N']
        warnings=list(graph.warnings),
        scene_id=graph.scene_id,
        room_type=None if graph.room_type is None else [graph.room_type[i] for i in kept_rows],
        room_label=None if graph.room_label is None else graph.room_label[keep],  # [N']
        room_label_extra=None if graph.room_label_extra is None else graph.room_label_extra[keep],
        room_target=None if graph.room_target is None else graph.room_target[keep],  # [N', A]
        has_room_target=None if graph.has_room_target is None else graph.has_room_target[keep],
    )


def augmentation_rng(seed: int, scene_id: str, k: int) -> np.random.Generator:
    """The generator for augmentation `k` of a scene: seeded from (seed, scene, k), stably."""
    if seed < 0 or k < 0:
        raise AugmentError(f"seed={seed} and k={k} must be non-negative integers")
    scene_key = int.from_bytes(hashlib.sha256(scene_id.encode()).digest()[:8], "little")
    return np.random.default_rng(np.random.SeedSequence([seed, scene_key, k]))


def delete_random_objects(
    graph: EncodedGraph,
    taxonomy: Taxonomy,
    fraction: float,
    rng: np.random.Generator,
    of_objects: bool = False,
) -> EncodedGraph:
    """One incomplete copy: round_half_up(fraction · N) random object rows deleted, N the nodes
    (the objects with `of_objects`)."""
    objects = object_rows(graph, taxonomy)
    count = deletion_count(objects.size if of_objects else graph.num_nodes, objects.size, fraction)
    chosen = rng.choice(objects, size=count, replace=False) if count else objects[:0]
    return drop_rows(graph, np.sort(chosen))


HEAVY_MODES = ("half", "rooms", "room_categories")
HEAVY_SEED_OFFSET = (
    1_000_000  # copy k of the heavy kind draws from augmentation_rng(.., offset + k)
)


def _delete_groups(
    graph: EncodedGraph, objects: np.ndarray, group: np.ndarray, p: float, rng: np.random.Generator
) -> EncodedGraph:
    """Delete the objects of each distinct `group` key (one per object row) with probability p."""
    keys, inverse = np.unique(group, return_inverse=True)  # [G], [M]
    hit = rng.random(keys.size) < p  # [G]
    return drop_rows(graph, objects[hit[inverse]])


def delete_rooms(
    graph: EncodedGraph, taxonomy: Taxonomy, p: float, rng: np.random.Generator
) -> EncodedGraph:
    """Every object of a room deleted, for each room (and the roomless group) with probability p."""
    if not 0.0 <= p <= 1.0:
        raise AugmentError(f"room deletion probability {p!r} must be within [0, 1]")
    objects = object_rows(graph, taxonomy)
    return _delete_groups(graph, objects, graph.room[objects], p, rng)


def delete_room_categories(
    graph: EncodedGraph, taxonomy: Taxonomy, p: float, rng: np.random.Generator
) -> EncodedGraph:
    """Every object of category c in room r deleted, for each such (r, c) with probability p."""
    if not 0.0 <= p <= 1.0:
        raise AugmentError(f"room-category deletion probability {p!r} must be within [0, 1]")
    objects = object_rows(graph, taxonomy)
    objects = objects[graph.category[objects] >= 0]
    num_cats = len(taxonomy.categories)
    key = (graph.room[objects] + 1) * num_cats + graph.category[objects]  # [M]
    return _delete_groups(graph, objects, key, p, rng)


def heavy_augment_graph(
    graph: EncodedGraph, taxonomy: Taxonomy, count: int, seed: int
) -> list[EncodedGraph]:
    """`count` heavily incomplete copies, cycling through `HEAVY_MODES` (see the module doc);
    copy k is seeded from (seed, scene, HEAVY_SEED_OFFSET + k)."""
    if count < 0:
        raise AugmentError(f"augmentation count {count} must be >= 0")
    out = []
    for k in range(count):
        rng = augmentation_rng(seed, graph.scene_id, HEAVY_SEED_OFFSET + k)
        mode = HEAVY_MODES[k % len(HEAVY_MODES)]
        if mode == "half":
            out.append(delete_random_objects(graph, taxonomy, 0.5, rng, of_objects=True))
        elif mode == "rooms":
            out.append(delete_rooms(graph, taxonomy, 0.5, rng))
        else:
            out.append(delete_room_categories(graph, taxonomy, 0.5, rng))
    return out


def augment_graph(
    graph: EncodedGraph, taxonomy: Taxonomy, count: int, fraction: float, seed: int
) -> list[EncodedGraph]:
    """`count` incomplete copies of a ground-truth graph, copy k seeded from (seed, scene, k)."""
    if count < 0:
        raise AugmentError(f"augmentation count {count} must be >= 0")
    return [
        delete_random_objects(graph, taxonomy, fraction, augmentation_rng(seed, graph.scene_id, k))
        for k in range(count)
    ]
