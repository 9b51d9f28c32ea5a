"""Inference on scene graphs with a trained CECI checkpoint: `Predictor.predict(graph)`.

Serving runs the folded fast path (`model.nn.fast_inference.FastCECI`) built straight from the
checkpoint's state dict, so neither `model.nn.network` nor torch_geometric is imported here.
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
from model.nn.fast_inference import FastCECI, FastInferenceError, set_torch_threads
from model.nn.label_layers import LabelLayers
from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

if TYPE_CHECKING:  # the reference network imports torch_geometric; serving never needs it
    from model.nn.explain import Explanation
    from model.nn.network import CECINet

__all__ = ["DEFAULT_CHECKPOINT", "CheckpointError", "ModelInfo", "Prediction", "Predictor"]


@dataclass(frozen=True)
class ModelInfo:
    """Which model answered: checkpoint name, version and the SHA-256 of the checkpoint file."""

    name: str
    version: str
    sha256: str


@dataclass
class Prediction:
    """Affordance distributions for the nodes whose class has a category, in input order."""

    affordances: dict[str, dict[str, float]]  # node id → {affordance: probability}, sums to 1
    categories: dict[str, str]  # node id → category name (same keys as `affordances`)
    classes: dict[str, str]  # node id → resolved class, for every object node with a class
    warnings: list[str] = field(default_factory=list)  # e.g. unknown labels, naming the node
    # With `use_labels`: node id → "label" | "context" | "label+context" (same keys as affordances)
    sources: dict[str, str] = field(default_factory=dict)
    # With `explain`: node id → its leave-one-out reasons (model.nn.explain)
    explanations: dict[str, Explanation] = field(default_factory=dict)


class Predictor:
    """A loaded checkpoint plus the taxonomy and raw mapping used to encode graphs.

    `model` is a `FastCECI`, or an eval-mode reference `CECINet`, which is folded into one
    here (later changes to that network's weights are not seen).
    """

    def __init__(
        self,
        model: FastCECI | CECINet,
        taxonomy: Taxonomy,
        mapping: RawMapping,
        info: ModelInfo,
        threads: int | None = None,
    ):
        self.model: FastCECI = (
            model if isinstance(model, FastCECI) else FastCECI.from_network(model.eval())
        )
        self.taxonomy = taxonomy
        self.mapping = mapping
        self.info = info
        self.threads = threads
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
        self.labels = LabelLayers()  # label evidence, open vocabulary and explanations

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path = DEFAULT_CHECKPOINT,
        taxonomy: Taxonomy | None = None,
        mapping: RawMapping | None = None,
    ) -> Predictor:
        """Load a checkpoint (default: the shipped one). Raises CheckpointError."""
        tax = taxonomy or load_taxonomy()
        ckpt = load_checkpoint_state(path, tax)
        try:
            fast = FastCECI.from_state_dict(ckpt.state, ckpt.config, strict=True)
        except FastInferenceError as exc:
            raise CheckpointError(
                f"checkpoint {str(Path(path))!r}: weights do not fit its config: {exc}"
            ) from exc
        info = ModelInfo(name=ckpt.name, version=ckpt.version, sha256=file_sha256(path))
        return cls(fast, tax, mapping or load_raw_mapping(taxonomy=tax), info)

    def _apply_threads(self) -> None:
        if self.threads is not None and torch.get_num_threads() != self.threads:
            set_torch_threads(self.threads)

    def _probs(self, enc: EncodedGraph) -> torch.Tensor:
        """float32 [N, A] per-category distributions (0 outside each node's category)."""
        self._apply_threads()
        return self.model.probs(enc, self._cat_mask)  # [N, A]

    def forward_probs(self, enc: EncodedGraph) -> np.ndarray:
        """The whole forward pass: encoded graph → float64 [N, A] per-category distributions."""
        return self._probs(enc).to(torch.float64).numpy()  # [N, A]

    def _distributions(self, enc: EncodedGraph, rows: np.ndarray) -> list[list[float]]:
        """Softmax over each category row's own slice: K lists, row k's first A_c entries.

        rows: int64 [K], the rows with a category. Only those rows and slices are computed
        (as `forward_probs(enc)[rows]` would give them, each cut to its slice and padded).
        """
        self._apply_threads()
        logits = self.model.forward_encoded(enc).numpy()  # float32 [N, A]
        cats = enc.category[rows]  # [K]
        offset = np.arange(self._widest)  # [W]
        cols = self._cat_start[cats][:, None] + offset  # [K, W]: the row's slice, then beyond
        inside = offset < self._cat_width[cats][:, None]  # [K, W]
        z = logits[rows[:, None], np.minimum(cols, logits.shape[1] - 1)]  # [K, W] float32
        z[~inside] = -np.inf
        z -= z.max(axis=1, keepdims=True)
        np.exp(z, out=z)  # 0 outside the slice
        z /= z.sum(axis=1, keepdims=True)
        return z.tolist()  # float32 → Python float exactly

    def predict(
        self,
        graph: SceneGraph,
        use_labels: bool = False,
        explain: bool = False,
        focus: str | None = None,
    ) -> Prediction:
        """Affordance distributions for every node whose class has an affordance category.

        `use_labels`: labels outside the mapping go through the open vocabulary and annotated
        labels are evidence (`model.taxonomy.label_evidence`); without it the estimate is the
        paper's, from class and context alone. `explain`: leave-one-out reasons per node
        (`model.nn.explain`; raises ExplainLimitError over its node bound), ranked by their
        effect on affordance `focus` where a node's category has it.
        """
        if not (use_labels or explain):
            return self._predict(graph, self.mapping)[0]
        return self.labels.predict(self, graph, use_labels, explain, focus)

    def _predict(self, graph: SceneGraph, mapping: RawMapping) -> tuple[Prediction, EncodedGraph]:
        enc = encode_graph(graph, self.taxonomy, mapping, with_targets=False)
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
        rows = np.flatnonzero(enc.category >= 0)  # [K] rows with a category, in input order
        if not rows.size:
            return Prediction({}, {}, classes, warnings), enc
        cats = enc.category[rows]  # [K]
        row_ids = ids[rows].tolist()
        # zip stops at each category's own length: row k's padding never reaches its dict.
        affs = self._cat_affs[cats].tolist()
        dists = map(dict, map(zip, affs, self._distributions(enc, rows)))
        affordances = dict(zip(row_ids, dists, strict=True))
        categories = dict(zip(row_ids, self._cat_names[cats].tolist(), strict=True))
        return Prediction(affordances, categories, classes, warnings), enc


def _objects(items: Sequence[object]) -> np.ndarray:
    """A 1-D object array of `items` (tuples stay elements, unlike `np.array`)."""
    out = np.empty(len(items), dtype=object)
    out[:] = items
    return out
