"""Success-probability estimators on encoded graphs: protocols, predictor adapters and the
independence product 1 − Π(1 − p_i).

Object success [N, A]: P(the object affords a) on its category's slice; room success [N, A]: on
room rows, P(the room holds an object of a's category that affords a | graph); 0 elsewhere.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from model.data.encoding import EncodedGraph
from model.nn.predictor import independence_product


class ObjectSuccess(Protocol):
    """Gives object success probabilities [N, A]."""

    def success_graph(self, enc: EncodedGraph) -> np.ndarray: ...


class RoomSuccess(Protocol):
    """Gives room success probabilities [N, A] on room rows."""

    def room_graph(self, enc: EncodedGraph) -> np.ndarray: ...


def independence_rooms(enc: EncodedGraph, success: np.ndarray) -> np.ndarray:
    """float64 [N, A]: per room row, 1 − Π(1 − p_i) over the objects in it (0 with none)."""
    return independence_product(enc, np.where((enc.category >= 0)[:, None], success, 0.0))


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
