"""Context estimates on scene graphs with a trained CECI checkpoint: `Predictor.predict(graph)`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from model.data.encoding import EncodedGraph, encode_graph
from model.graph.scene_graph import Layer, SceneGraph
from model.nn.categories import category_mask, category_softmax
from model.nn.checkpoint import (
    CheckpointError,
    TaxonomyMismatchError,
    file_sha256,
    load_checkpoint,
)
from model.nn.context import ContextNet, LabelLayout, context_inputs
from model.nn.estimates import Estimates, ModelInfo, Prediction
from model.nn.evidence import KnownOutcomes
from model.nn.gcn import CECINet, normalized_adjacency
from model.nn.labelled import LabelOptions
from model.nn.observations import Observation, apply_observations, known_outcomes, observed
from model.nn.trained_taxonomy import compare, restricted_mapping, taxonomy_record
from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.room_types import RoomTypes, load_room_types
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy
from model.work_budget import WorkBudget

__all__ = [
    "DEFAULT_CHECKPOINT",
    "CheckpointError",
    "Estimates",
    "ModelInfo",
    "Prediction",
    "Predictor",
    "TaxonomyMismatchError",
    "set_torch_threads",
]


def set_torch_threads(n: int) -> None:
    """Set torch's intra-op thread count (the service calls this from CECI_TORCH_THREADS)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"torch thread count must be an int >= 1, got {n!r}")
    torch.set_num_threads(n)


class Predictor:
    """An eval-mode network plus the taxonomy, raw mapping and room types graphs are encoded
    with. `notes` lists what today's taxonomy files add that the model does not know."""

    def __init__(
        self,
        model: CECINet | ContextNet,
        taxonomy: Taxonomy,
        mapping: RawMapping,
        info: ModelInfo,
        threads: int | None = None,
        room_types: RoomTypes | None = None,
        notes: Sequence[str] = (),
        untrained: RawMapping | None = None,
    ):
        self.model = model.eval()
        self.taxonomy = taxonomy
        self.mapping = mapping
        self.room_types = room_types or load_room_types()
        self.info = info
        self.threads = threads
        self.notes = list(notes)
        self.labels = LabelOptions()  # label evidence, open vocabulary and explanations
        # A room's estimate is at least each of its objects' (`bound_rooms_by_objects`).
        self.coherent_rooms = True
        self._layout = LabelLayout.of(taxonomy)
        slices = list(taxonomy.output_slices.values())
        self._cat_mask = category_mask([s.stop - s.start for s in slices])  # bool [C, A]
        # Per category index, as object arrays: one fancy index picks them for all K rows.
        self._cat_names = _objects(list(taxonomy.categories))  # [C] str
        self._cat_affs = _objects(
            [tuple(cat.affordances) for cat in taxonomy.categories.values()]
        )  # [C] tuple[str, ...]: category c's affordances, in output order
        self._class_names = _objects(taxonomy.classes)  # [n_classes] str
        self._cat_start = np.asarray([s.start for s in slices], dtype=np.int64)  # [C]
        self._widest = int(max((s.stop - s.start for s in slices), default=0))
        # Today's mapping, when today's taxonomy has categories the model lacks: the classes of
        # those categories, for a warning on each object of them.
        self._untrained = untrained
        self._untrained_classes: dict[str, str] = {}
        if untrained is not None:
            for name, cat in untrained.taxonomy.categories.items():
                if name not in taxonomy.categories:
                    self._untrained_classes |= dict.fromkeys(cat.classes, name)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path = DEFAULT_CHECKPOINT,
        taxonomy: Taxonomy | None = None,
        mapping: RawMapping | None = None,
    ) -> Predictor:
        """Load a checkpoint (default: the shipped one) with `taxonomy` and `mapping`, which may add
        to its taxonomy. Raises CheckpointError (TaxonomyMismatchError for a contradiction)."""
        reference = taxonomy or load_taxonomy()
        ckpt = load_checkpoint(path, reference)
        served = ckpt.taxonomy
        full = mapping or load_raw_mapping(taxonomy=reference)
        found = compare(taxonomy_record(served), full.taxonomy)
        if found.conflicts:
            raise TaxonomyMismatchError(
                f"the raw mapping's taxonomy ({full.taxonomy.source}) contradicts the one "
                f"checkpoint {str(Path(path))!r} was trained with: " + "; ".join(found.conflicts)
            )
        usable = full if full.taxonomy is served else restricted_mapping(full, served)
        info = ModelInfo(name=ckpt.name, version=ckpt.version, sha256=file_sha256(path))
        return cls(
            ckpt.model,
            served,
            usable,
            info,
            room_types=ckpt.room_vocabulary,
            notes=ckpt.notes,
            untrained=full if found.new_categories else None,
        )

    @property
    def has_success_head(self) -> bool:
        """Whether the model estimates success and rooms itself (v2), or they are derived
        from its distributions (v1)."""
        return isinstance(self.model, ContextNet)

    def encode(self, graph: SceneGraph, mapping: RawMapping | None = None) -> EncodedGraph:
        """The graph as the model reads it (no targets), by `mapping` (default: `self.mapping`)."""
        return encode_graph(
            graph, self.taxonomy, mapping or self.mapping, room_types=self.room_types
        )

    def _apply_threads(self) -> None:
        if self.threads is not None and torch.get_num_threads() != self.threads:
            set_torch_threads(self.threads)

    def forward_probs(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: each category row's per-category distribution (0 elsewhere)."""
        return self.forward_all(enc).distribution

    def forward_success(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: each category row's success probabilities (0 outside its slice)."""
        return self.forward_all(enc, rooms=False).success

    def forward_rooms(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: each room row's room-level estimates (other rows 0)."""
        return self.forward_all(enc).rooms

    def forward_all(
        self, enc: EncodedGraph, rooms: bool = True, outcomes: KnownOutcomes | None = None
    ) -> Estimates:
        """All three estimates of one forward pass, as float64 [N, A] arrays (with `rooms`
        False, the room-level estimates are left out: all 0), knowing `outcomes` (bool [N, A]
        each) where the network reads them."""
        n, a = enc.num_nodes, self.taxonomy.num_outputs
        dist, success, room = self._heads(enc, rooms, outcomes)
        est = Estimates(np.zeros((n, a)), np.zeros((n, a)), np.zeros((n, a)))
        rows = np.flatnonzero(enc.category >= 0)  # [K]
        est.distribution[rows], est.success[rows] = dist, success
        if rooms:
            est.rooms[enc.labels == self._layout.room] = room
        return est

    @property
    def reads_evidence(self) -> bool:
        """Whether the network reads other objects' known outcomes."""
        return isinstance(self.model, ContextNet) and self.model.config.evidence

    def _heads(
        self, enc: EncodedGraph, rooms: bool = True, outcomes: KnownOutcomes | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """float64 [K, A] distributions and success of the category rows (in row order), and
        [R, A] estimates of the room rows (in row order; empty without `rooms`), knowing
        `outcomes` (bool [N, A] each) where the network reads them."""
        self._apply_threads()
        n, a = enc.num_nodes, self.taxonomy.num_outputs
        rows = np.flatnonzero(enc.category >= 0)  # [K]
        if isinstance(self.model, CECINet):
            with torch.inference_mode():
                labels = torch.from_numpy(np.asarray(enc.labels, dtype=np.int64))  # [N]
                logits = self.model(labels, normalized_adjacency(enc.edge_index, n))  # [N, A]
                category = torch.from_numpy(np.asarray(enc.category, dtype=np.int64))  # [N]
                probs = category_softmax(logits, category, self._cat_mask).double().numpy()
            room_rows = enc.labels == self._layout.room
            room = independence_product(enc, probs)[room_rows] if rooms else np.zeros((0, a))
            return probs[rows], probs[rows], room
        x = context_inputs(enc, self._layout, self.model.config)  # x.obj_rows == rows
        if outcomes is not None and self.model.config.evidence:
            known = KnownOutcomes(outcomes.known[x.obj_rows], outcomes.afforded[x.obj_rows])
            x = x.with_outcomes(known, self.model.config.category_sizes)
        with torch.inference_mode():
            out = self.model(x)
            cat = torch.from_numpy(x.obj_cat)  # [K]
            dist = category_softmax(out.distribution, cat, self._cat_mask).double()  # [K, A]
            success = torch.sigmoid(out.success.double()) * self._cat_mask[cat]  # [K, A]
            room = torch.sigmoid(out.room.double()).numpy() if rooms else np.zeros((0, a))
        if rooms and self.coherent_rooms:
            bound_rooms_by_objects(enc, x.room_rows, success.numpy(), room)
        return dist.numpy(), success.numpy(), room

    def _slices(self, values: np.ndarray, cats: np.ndarray) -> np.ndarray:
        """[K, W]: row k's category slice of values [K, A] (then padding up to the widest)."""
        offset = np.arange(self._widest)  # [W]
        cols = self._cat_start[cats][:, None] + offset  # [K, W]: the row's slice, then beyond
        rows = np.arange(len(cats))[:, None]
        return values[rows, np.minimum(cols, values.shape[1] - 1)]  # [K, W]

    def _room_dicts(
        self, ids: np.ndarray, room_rows: np.ndarray, probs: np.ndarray
    ) -> dict[str, dict[str, dict[str, float]]]:
        """room id → {category: {affordance: p}} from probs float64 [R, A] (rows of room_rows)."""
        cats = self._cat_names.tolist()
        affs = self._cat_affs.tolist()
        starts = self._cat_start.tolist()
        out: dict[str, dict[str, dict[str, float]]] = {}
        for rid, row in zip(ids[room_rows].tolist(), probs.tolist(), strict=True):
            out[rid] = {
                c: dict(zip(a, row[s : s + len(a)], strict=True))
                for c, a, s in zip(cats, affs, starts, strict=True)
            }
        return out

    def predict(
        self,
        graph: SceneGraph,
        use_labels: bool = False,
        explain: bool = False,
        focus: str | None = None,
        *,
        budget: WorkBudget | None = None,
        observations: Sequence[Observation] = (),
    ) -> Prediction:
        """Distributions and success probabilities for every node whose class has an affordance
        category, and room-level estimates for every room. With `use_labels`, named objects'
        annotations are input to the others' estimates; `observations` fix their objects'
        success and, likewise, inform the others. Raises ObservationError for observations that
        do not fit the graph, WorkCancelled when `budget` stops it."""
        if not (use_labels or explain):
            prediction = self.predict_with_encoding(graph, observations=observations)[0]
        else:
            prediction = self.labels.predict(
                self, graph, use_labels, explain, focus, budget, observations=observations
            )
        apply_observations(graph, prediction, prediction.observed)
        return prediction

    def predict_with_encoding(
        self,
        graph: SceneGraph,
        mapping: RawMapping | None = None,
        *,
        observations: Sequence[Observation] = (),
        named: bool = False,
    ) -> tuple[Prediction, EncodedGraph]:
        """The context estimate of `graph` encoded by `mapping` (default: `self.mapping`), and
        that encoding. A network that reads evidence also reads the `observations` and, with
        `named`, the annotations that objects' names give through `mapping`."""
        enc = self.encode(graph, mapping)
        seen = observed(graph, enc, observations, self.taxonomy)
        outcomes = None
        if self.reads_evidence and (seen or named):
            by_name = (mapping or self.mapping) if named else None
            outcomes = known_outcomes(graph, enc, self.taxonomy, seen, by_name)
        warnings = [*graph.warnings, *enc.warnings, *self._untrained_warnings(graph, enc)]
        if seen and not self.reads_evidence:
            warnings.append(
                f"model {self.info.name} {self.info.version} reads no evidence: observations fix "
                "their own objects' success only, and no other estimate moves"
            )
        ids = _objects(enc.node_ids)  # [N] str
        # Input labels are the classes, then the structural labels: rows below n_classes are
        # exactly the object nodes that resolved to a class (buildings and rooms never do).
        class_rows = np.flatnonzero(enc.labels < len(self._class_names))  # [M]
        classes = dict(
            zip(
                ids[class_rows].tolist(),
                self._class_names[enc.labels[class_rows]].tolist(),
                strict=True,
            )
        )
        room_rows = np.flatnonzero(enc.labels == self._layout.room)  # [R]
        rows = np.flatnonzero(enc.category >= 0)  # [K] rows with a category, in input order
        cats = enc.category[rows]  # [K]
        dist, succ, room_probs = self._heads(enc, outcomes=outcomes)
        rooms = self._room_dicts(ids, room_rows, room_probs)
        head = self.has_success_head
        if not rows.size:
            return Prediction({}, {}, classes, warnings, {}, rooms, head, observed=seen), enc
        dist_lists = self._slices(dist, cats).tolist()  # [K, W]
        success_lists = self._slices(succ, cats).tolist() if head else dist_lists
        row_ids = ids[rows].tolist()
        # zip stops at each category's own length: row k's padding never reaches its dict.
        affs = self._cat_affs[cats].tolist()
        affordances = dict(zip(row_ids, map(dict, map(zip, affs, dist_lists)), strict=True))
        success = dict(zip(row_ids, map(dict, map(zip, affs, success_lists)), strict=True))
        categories = dict(zip(row_ids, self._cat_names[cats].tolist(), strict=True))
        prediction = Prediction(affordances, categories, classes, warnings, success, rooms, head)
        prediction.observed = seen
        return prediction, enc

    def _untrained_warnings(self, graph: SceneGraph, enc: EncodedGraph) -> list[str]:
        """A warning per object of a category today's taxonomy has and the model lacks."""
        if self._untrained is None:
            return []
        out = []
        node = graph.node
        for i in np.flatnonzero(enc.category < 0).tolist():
            n = node(enc.node_ids[i])
            if n.layer is not Layer.OBJECT:
                continue
            cls, _ = self._untrained.resolve_object(n.label, n.raw_label)
            category = self._untrained_classes.get(cls or "")
            if category is not None:
                out.append(
                    f"node {n.id!r}: class {cls!r} is in taxonomy category {category!r}, "
                    f"which model {self.info.name} {self.info.version} was not trained with; "
                    "it gets no estimate"
                )
        return out


def bound_rooms_by_objects(
    enc: EncodedGraph, room_rows: np.ndarray, success: np.ndarray, rooms: np.ndarray
) -> None:
    """Raise rooms [R, A] (at `room_rows` int64 [R], ascending) in place to at least the success
    [K, A] of each object in them."""
    room_of = enc.room[enc.category >= 0]  # [K]: each object's room row, -1 none
    inside = room_of >= 0
    np.maximum.at(rooms, np.searchsorted(room_rows, room_of[inside]), success[inside])


def independence_product(enc: EncodedGraph, probs: np.ndarray) -> np.ndarray:
    """float64 [N, A]: at each room row, 1 - prod_i (1 - p_i) over the room's objects i
    (probs [N, A], 0 outside each object's category slice); other rows 0."""
    log_miss = np.zeros(probs.shape)  # [N, A]: log prod (1 - p_i), at each room's row
    inside = np.flatnonzero(enc.room >= 0)
    with np.errstate(divide="ignore"):  # p = 1 gives log 0 = -inf: the room surely holds one
        np.add.at(log_miss, enc.room[inside], np.log1p(-np.clip(probs[inside], 0.0, 1.0)))
    result: np.ndarray = 1.0 - np.exp(log_miss)  # rows without objects: 1 - e^0 = 0
    return result


def _objects(items: Sequence[object]) -> np.ndarray:
    """A 1-D object array of `items` (tuples stay elements, unlike `np.array`)."""
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out
