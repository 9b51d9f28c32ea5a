"""Inference on scene graphs with a trained CECI checkpoint: `Predictor.predict(graph)`.

Serving runs a folded fast path built straight from the checkpoint's state dict
(`model.nn.fast_context.FastContextNet` for v2, `model.nn.fast_inference.FastCECI` for the v1
GCN), so neither `model.nn.network` nor torch_geometric is imported here.

Every prediction holds three estimates:

- `affordances`: the paper's per-category distribution of each object (sums to 1);
- `success`: P(this object affords a) per affordance of its category (independent, calibrated);
- `rooms`: per room and category, P(the room holds >= 1 object of that category that affords
  a | the graph), for every room, objects of the category observed there or not.

A v1 checkpoint has only the distribution; its `success` is that distribution (p_a = the
distribution's value, the old behaviour) and its `rooms` the independence product
1 - prod_i (1 - p_i) over the room's observed objects of the category (0 with none).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from model.data.encoding import EncodedGraph, encode_graph
from model.graph.scene_graph import SceneGraph
from model.nn.checkpoint import CheckpointError, file_sha256, load_checkpoint_state
from model.nn.config import ContextConfig
from model.nn.context import ContextNet, LabelLayout
from model.nn.fast_context import FastContextError, FastContextNet
from model.nn.fast_inference import FastCECI, FastInferenceError, set_torch_threads
from model.nn.label_layers import LabelLayers
from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.room_types import RoomTypes, load_room_types
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

if TYPE_CHECKING:  # the reference network imports torch_geometric; serving never needs it
    from model.nn.explain import Explanation
    from model.nn.network import CECINet

__all__ = [
    "DEFAULT_CHECKPOINT",
    "CheckpointError",
    "Estimates",
    "ModelInfo",
    "Prediction",
    "Predictor",
]


@dataclass(frozen=True)
class ModelInfo:
    """Which model answered: checkpoint name, version and the SHA-256 of the checkpoint file."""

    name: str
    version: str
    sha256: str


@dataclass
class Prediction:
    """The estimates for the nodes whose class has a category (in input order) and every room."""

    affordances: dict[str, dict[str, float]]  # node id → {affordance: probability}, sums to 1
    categories: dict[str, str]  # node id → category name (same keys as `affordances`)
    classes: dict[str, str]  # node id → resolved class, for every object node with a class
    warnings: list[str] = field(default_factory=list)  # e.g. unknown labels, naming the node
    # node id → {affordance: P(it affords a)} (same keys as `affordances`; not a distribution)
    success: dict[str, dict[str, float]] = field(default_factory=dict)
    # room id → {category: {affordance: P(room holds >= 1 object of it that affords a)}}
    rooms: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    # Whether `rooms` come from a room-level head (v2), not the independence product (v1)
    room_head: bool = False
    # With `use_labels`: node id → "label" | "context" | "label+context" (same keys as affordances)
    sources: dict[str, str] = field(default_factory=dict)
    # With `explain`: node id → its leave-one-out reasons (model.nn.explain)
    explanations: dict[str, Explanation] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Estimates:
    """One forward pass as arrays over the N rows of an encoded graph (0 where none applies)."""

    distribution: np.ndarray  # float64 [N, A]: per-category distributions of category rows
    success: np.ndarray  # float64 [N, A]: success probabilities of category rows
    rooms: np.ndarray  # float64 [N, A]: room-level estimates of room rows


class Predictor:
    """A loaded checkpoint plus the taxonomy, raw mapping and room types used to encode graphs.

    `model` is a `FastContextNet` or `FastCECI`, or an eval-mode reference network
    (`ContextNet`, `CECINet`), which is folded here (later changes to its weights are not seen).
    """

    def __init__(
        self,
        model: FastContextNet | FastCECI | ContextNet | CECINet,
        taxonomy: Taxonomy,
        mapping: RawMapping,
        info: ModelInfo,
        threads: int | None = None,
        room_types: RoomTypes | None = None,
    ):
        self.model: FastContextNet | FastCECI
        if isinstance(model, FastContextNet | FastCECI):
            self.model = model
        elif isinstance(model, ContextNet):
            self.model = FastContextNet.from_network(model.eval())
        else:
            self.model = FastCECI.from_network(model.eval())
        self.taxonomy = taxonomy
        self.mapping = mapping
        self.room_types = room_types or load_room_types()
        self.info = info
        self.threads = threads
        self._layout = LabelLayout.of(taxonomy)
        self.labels = LabelLayers()  # label evidence, open vocabulary and explanations
        # A room's estimate is at least each of its objects' (`bound_rooms_by_objects`).
        self.coherent_rooms = True
        slices = list(taxonomy.output_slices.values())
        self._cat_mask = torch.zeros(len(slices), taxonomy.num_outputs, dtype=torch.bool)  # [C, A]
        for c, s in enumerate(slices):
            self._cat_mask[c, s] = True
        # Per category index, as object arrays: one fancy index picks them for all K rows.
        self._cat_names = _objects(list(taxonomy.categories))  # [C] str
        self._cat_affs = _objects(
            [tuple(cat.affordances) for cat in taxonomy.categories.values()]
        )  # [C] tuple[str, ...]: category c's affordances, in output order
        self._class_names = _objects(taxonomy.classes)  # [n_classes] str
        self._cat_start = np.asarray([s.start for s in slices], dtype=np.int64)  # [C]
        self._cat_width = np.asarray([s.stop - s.start for s in slices], dtype=np.int64)  # [C]
        self._widest = int(self._cat_width.max(initial=0))

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path = DEFAULT_CHECKPOINT,
        taxonomy: Taxonomy | None = None,
        mapping: RawMapping | None = None,
    ) -> Predictor:
        """Load a checkpoint (default: the shipped one). Raises CheckpointError."""
        tax = taxonomy or load_taxonomy()
        types = load_room_types()
        ckpt = load_checkpoint_state(path, tax, types)
        fast: FastContextNet | FastCECI
        try:
            if isinstance(ckpt.config, ContextConfig):
                fast = FastContextNet.from_state_dict(ckpt.state, ckpt.config, strict=True)
            else:
                fast = FastCECI.from_state_dict(ckpt.state, ckpt.config, strict=True)
        except (FastInferenceError, FastContextError) as exc:
            raise CheckpointError(
                f"checkpoint {str(Path(path))!r}: weights do not fit its config: {exc}"
            ) from exc
        info = ModelInfo(name=ckpt.name, version=ckpt.version, sha256=file_sha256(path))
        return cls(fast, tax, mapping or load_raw_mapping(taxonomy=tax), info, room_types=types)

    @property
    def has_success_head(self) -> bool:
        """Whether the model estimates success and rooms itself (v2), or they are derived
        from its distributions (v1)."""
        return isinstance(self.model, FastContextNet)

    def encode(self, graph: SceneGraph, mapping: RawMapping | None = None) -> EncodedGraph:
        """The graph as the model reads it (no targets), by `mapping` (default: the reviewed one)."""
        return encode_graph(
            graph, self.taxonomy, mapping or self.mapping, room_types=self.room_types
        )

    def _apply_threads(self) -> None:
        if self.threads is not None and torch.get_num_threads() != self.threads:
            set_torch_threads(self.threads)

    def forward_probs(self, enc: EncodedGraph) -> np.ndarray:
        """The whole forward pass: encoded graph → float64 [N, A] per-category distributions."""
        return self.forward_all(enc).distribution

    def forward_success(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: each category row's success probabilities (0 outside its slice)."""
        return self.forward_all(enc).success

    def forward_rooms(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: each room row's room-level estimates (other rows 0)."""
        return self.forward_all(enc).rooms

    def forward_all(self, enc: EncodedGraph) -> Estimates:
        """All three estimates of one forward pass, as float64 [N, A] arrays."""
        self._apply_threads()
        n, a = enc.num_nodes, self.taxonomy.num_outputs
        if isinstance(self.model, FastContextNet):
            res = self.model.forward_encoded(enc, self._layout)
            x = res.inputs
            with torch.inference_mode():  # float32 arithmetic, float64 results
                cat = torch.as_tensor(x.obj_cat, dtype=torch.long)
                mask = self._cat_mask.index_select(0, cat)  # bool [M, A]
                z = res.distribution.masked_fill(~mask, float("-inf"))  # [M, A]
                # By hand: torch.softmax over 12 columns took 0.38 ms for 1,767 rows, this 0.05.
                dist = (z - z.amax(dim=1, keepdim=True)).exp_()  # 0 outside the slice
                dist /= dist.sum(dim=1, keepdim=True)
                success = torch.sigmoid(res.success).masked_fill(~mask, 0.0)
                room = torch.sigmoid(res.room)  # [R, A]
            out = [np.zeros((n, a)) for _ in range(3)]
            out[0][x.obj_rows] = dist.numpy()
            out[1][x.obj_rows] = success.numpy()
            out[2][x.room_rows] = room.numpy()
            if self.coherent_rooms:
                bound_rooms_by_objects(enc, out[1], out[2])
            return Estimates(*out)
        probs = self.model.probs(enc, self._cat_mask).to(torch.float64).numpy()  # [N, A]
        return Estimates(probs, probs.copy(), independence_product(enc, probs))

    def _slices(self, values: np.ndarray, cats: np.ndarray) -> np.ndarray:
        """[K, W]: row k's category slice of values [K, A] (then padding up to the widest)."""
        offset = np.arange(self._widest)  # [W]
        cols = self._cat_start[cats][:, None] + offset  # [K, W]: the row's slice, then beyond
        rows = np.arange(len(cats))[:, None]
        return values[rows, np.minimum(cols, values.shape[1] - 1)]  # [K, W]

    def _softmax_slices(self, logits: np.ndarray, cats: np.ndarray) -> np.ndarray:
        """float32 [K, W]: softmax over each row's own category slice (0 in the padding).

        logits: float32 [K, A], the rows with a category (cats: int64 [K]).
        """
        z = self._slices(logits, cats)  # [K, W] float32
        z[np.arange(self._widest) >= self._cat_width[cats][:, None]] = -np.inf
        z -= z.max(axis=1, keepdims=True)
        np.exp(z, out=z)  # 0 outside the slice
        z /= z.sum(axis=1, keepdims=True)
        return z

    def _unslice(
        self, sliced: np.ndarray, rows: np.ndarray, cats: np.ndarray, n: int
    ) -> np.ndarray:
        """float64 [n, A]: sliced [K, W] put back at rows' category slices (0 elsewhere)."""
        out = np.zeros((n, self.taxonomy.num_outputs))
        offset = np.arange(self._widest)  # [W]
        inside = offset < self._cat_width[cats][:, None]  # [K, W]
        cols = self._cat_start[cats][:, None] + offset  # [K, W]
        out[np.broadcast_to(rows[:, None], cols.shape)[inside], cols[inside]] = sliced[inside]
        return out

    def _sigmoid_slices(self, logits: np.ndarray, cats: np.ndarray) -> np.ndarray:
        """float64 [K, W]: sigmoid of each row's own category slice (the padding is cut by the
        caller's zip, or left out by `_unslice`)."""
        z = self._slices(logits, cats).astype(np.float64)  # [K, W]
        out: np.ndarray = 0.5 * (1.0 + np.tanh(0.5 * z))
        return out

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
    ) -> Prediction:
        """Distributions and success probabilities for every node whose class has an affordance
        category, and room-level estimates for every room.

        `use_labels`: labels outside the mapping go through the open vocabulary and annotated
        labels are evidence (`model.taxonomy.label_evidence`); without it the estimate is from
        class and context alone. `explain`: leave-one-out reasons per node (`model.nn.explain`;
        raises ExplainLimitError over its node bound), ranked by their effect on affordance
        `focus` where a node's category has it.
        """
        if not (use_labels or explain):
            return self._predict(graph, self.mapping)[0]
        return self.labels.predict(self, graph, use_labels, explain, focus)

    def _predict(self, graph: SceneGraph, mapping: RawMapping) -> tuple[Prediction, EncodedGraph]:
        enc = self.encode(graph, mapping)
        warnings = [*graph.warnings, *enc.warnings]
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
        self._apply_threads()
        if isinstance(self.model, FastContextNet):
            res = self.model.forward_encoded(enc, self._layout)
            # The model's object rows are exactly `rows`: those with a category, in row order.
            dist_lists = self._softmax_slices(res.distribution.numpy(), cats).tolist()
            succ = self._sigmoid_slices(res.success.numpy(), cats)  # float64 [K, W]
            success_lists = succ.tolist()
            room_probs = torch.sigmoid(res.room.to(torch.float64)).numpy()  # [R, A]
            if self.coherent_rooms and rows.size:
                full = np.zeros((enc.num_nodes, self.taxonomy.num_outputs))  # [N, A]
                full[room_rows] = room_probs
                bound_rooms_by_objects(enc, self._unslice(succ, rows, cats, enc.num_nodes), full)
                room_probs = full[room_rows]
        else:
            logits = self.model.forward_encoded(enc).numpy()  # float32 [N, A]
            dist = self._softmax_slices(logits[rows], cats)  # [K, W]
            dist_lists = success_lists = dist.tolist()  # float32 → Python float exactly
            probs = self._unslice(dist, rows, cats, enc.num_nodes)  # [N, A]
            room_probs = independence_product(enc, probs)[room_rows]
        rooms = self._room_dicts(ids, room_rows, room_probs)
        if not rows.size:
            return Prediction({}, {}, classes, warnings, {}, rooms, self.has_success_head), enc
        row_ids = ids[rows].tolist()
        # zip stops at each category's own length: row k's padding never reaches its dict.
        affs = self._cat_affs[cats].tolist()
        affordances = dict(zip(row_ids, map(dict, map(zip, affs, dist_lists)), strict=True))
        success = dict(zip(row_ids, map(dict, map(zip, affs, success_lists)), strict=True))
        categories = dict(zip(row_ids, self._cat_names[cats].tolist(), strict=True))
        head = self.has_success_head
        return Prediction(affordances, categories, classes, warnings, success, rooms, head), enc


def bound_rooms_by_objects(enc: EncodedGraph, success: np.ndarray, rooms: np.ndarray) -> None:
    """Raise each room row of rooms [N, A] to at least the success [N, A] of every object in it
    (in place): a room holds a suitable object at least as surely as any one of its objects is
    one. (The room head is fitted to rooms whose objects' kinds are known; see the README.)"""
    inside = np.flatnonzero((enc.room >= 0) & (enc.category >= 0))  # [K'] objects in rooms
    np.maximum.at(rooms, enc.room[inside], success[inside])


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
