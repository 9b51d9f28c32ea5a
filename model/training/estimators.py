"""Success-probability estimators on encoded graphs, their ground truth, and partial graphs.

Array conventions (N rows of an `EncodedGraph`, A = taxonomy.num_outputs columns, each column
one affordance of one category):

- object success [N, A]: on a row with category c, P(the object affords a) for each a of c's
  slice (independent, not a distribution); 0 elsewhere;
- room success [N, A]: on a room row, P(the room holds at least one object of a's category
  that affords a | the graph), every column; 0 on other rows.

Truth: an object affords a when the binary annotation of its raw name has a (target > 0); a
room holds a suitable object when an object of its *full* graph does (objects without an
annotated sub-category, e.g. a plain "chair", count as not suitable).

`DistributionSuccess` is the previous (v1) model under these definitions: success = its
distribution values, rooms = the independence product 1 − Π(1 − p_i) of its objects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from model.data.augment import augmentation_rng, delete_random_objects
from model.data.encoding import EncodedGraph
from model.taxonomy.taxonomy import Taxonomy


class ObjectSuccess(Protocol):
    """Gives object success probabilities [N, A]."""

    def success_graph(self, enc: EncodedGraph) -> np.ndarray: ...


class RoomSuccess(Protocol):
    """Gives room success probabilities [N, A] on room rows."""

    def room_graph(self, enc: EncodedGraph) -> np.ndarray: ...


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


def independence_rooms(enc: EncodedGraph, success: np.ndarray) -> np.ndarray:
    """float64 [N, A]: per room row, 1 − Π(1 − p_i) over the objects in it (0 with none)."""
    log_fail = np.zeros((enc.num_nodes, success.shape[1]))  # [N, A]: Σ log(1 − p) per room
    obj = np.flatnonzero((enc.room >= 0) & (enc.category >= 0))
    with np.errstate(divide="ignore"):
        np.add.at(log_fail, enc.room[obj], np.log1p(-np.clip(success[obj], 0.0, 1.0)))
    out = 1.0 - np.exp(log_fail)
    is_room = np.zeros(enc.num_nodes, dtype=bool)
    is_room[enc.room[enc.room >= 0]] = True
    out[~is_room] = 0.0
    return out


class IndependenceRooms:
    """Room success by the independence product of an object estimator's success."""

    def __init__(self, objects: ObjectSuccess):
        self.objects = objects

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        return independence_rooms(enc, self.objects.success_graph(enc))


class DistributionSuccess:
    """A distribution-only (v1) predictor: success = its distribution values; rooms = their
    independence product."""

    def __init__(self, predictor: Any):
        self.predictor = predictor

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.predictor.forward_probs(enc), dtype=np.float64)  # [N, A]

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        return independence_rooms(enc, self.success_graph(enc))


class PredictorSuccess:
    """A predictor with success and room heads (`forward_success`, `forward_rooms`: encoded
    graph → [N, A])."""

    def __init__(self, predictor: Any):
        self.predictor = predictor

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.predictor.forward_success(enc), dtype=np.float64)  # [N, A]

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.predictor.forward_rooms(enc), dtype=np.float64)  # [N, A]


def has_room_types(graphs: Sequence[EncodedGraph]) -> bool:
    """Whether any graph gives a room its type as a model input (`room_label` >= 0)."""
    labels = [getattr(g, "room_label", None) for g in graphs]
    return any(lab is not None and bool((np.asarray(lab) >= 0).any()) for lab in labels)


def without_room_types(enc: EncodedGraph) -> EncodedGraph:
    """A copy of `enc` whose rooms carry no type input (`room_label` all -1), if it has any."""
    if not has_room_types([enc]):
        return enc
    withheld: dict[str, Any] = {"room_label": np.full(enc.num_nodes, -1, dtype=np.int64)}  # [N]
    return dataclasses.replace(enc, **withheld)


class WithoutRoomTypes:
    """An estimator run on graphs whose room types are withheld."""

    def __init__(self, inner: Any):
        self.inner = inner

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.inner.success_graph(without_room_types(enc)))

    def room_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.inner.room_graph(without_room_types(enc)))


def checkpoint_estimator(predictor: Any) -> DistributionSuccess | PredictorSuccess:
    """The estimator of a loaded checkpoint: its own success and room heads where the predictor
    has them, else the v1 definitions (`DistributionSuccess`)."""
    if hasattr(predictor, "forward_success") and hasattr(predictor, "forward_rooms"):
        return PredictorSuccess(predictor)
    return DistributionSuccess(predictor)


# ------------------------------------------------------------------ partial graphs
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
