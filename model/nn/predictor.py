"""Inference on scene graphs with a trained CECI checkpoint: `Predictor.predict(graph)`.

Serving runs the folded fast path (`model.nn.fast_inference.FastCECI`) built straight from the
checkpoint's state dict, so neither `model.nn.network` nor torch_geometric is imported here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np
import torch

from model.data.encoding import EncodedGraph, encode_graph
from model.graph.scene_graph import SceneGraph
from model.nn.checkpoint import CheckpointError, file_sha256, load_checkpoint_state
from model.nn.fast_inference import FastCECI, FastInferenceError, set_torch_threads
from model.paths import DEFAULT_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

if TYPE_CHECKING:  # the reference network imports torch_geometric; serving never needs it
    from model.nn.network import CECINet

T = TypeVar("T")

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
        # Per category index: (name, first output, end output, affordance names).
        self._cat_rows = [
            (name, s.start, s.stop, cat.affordances)
            for (name, cat), s in zip(taxonomy.categories.items(), slices, strict=True)
        ]
        self._cat_names = [row[0] for row in self._cat_rows]
        self._cat_affs = [tuple(row[3]) for row in self._cat_rows]
        self._widest = max((s.stop - s.start for s in slices), default=0)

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

        rows: int64 [K], the rows with a category. Only those rows and slices are computed;
        equal to `forward_probs(enc)[rows]` restricted to each row's slice.
        """
        self._apply_threads()
        logits = self.model.forward_encoded(enc).numpy()  # float32 [N, A]
        cats = enc.category[rows]  # [K]
        out = np.zeros((rows.size, self._widest), dtype=np.float32)  # [K, max A_c]
        for c in np.unique(cats).tolist():
            _, start, stop, _ = self._cat_rows[c]
            k = np.flatnonzero(cats == c)  # [K_c]
            z = logits[rows[k], start:stop]  # [K_c, A_c] (a copy)
            z -= z.max(axis=1, keepdims=True)
            np.exp(z, out=z)
            z /= z.sum(axis=1, keepdims=True)
            out[k, : stop - start] = z
        return out.tolist()  # float32 → Python float exactly

    def predict(self, graph: SceneGraph) -> Prediction:
        """Affordance distributions for every node whose class has an affordance category."""
        enc = encode_graph(graph, self.taxonomy, self.mapping, with_targets=False)
        warnings = [*graph.warnings, *enc.warnings]
        node_ids = enc.node_ids
        # Input labels are the classes, then the structural labels: rows below n_classes are
        # exactly the object nodes that resolved to a class (buildings and rooms never do).
        class_rows = np.flatnonzero(enc.labels < len(self.taxonomy.classes))  # [M]
        classes = dict(
            zip(
                _pick(node_ids, class_rows),
                _pick(self.taxonomy.classes, enc.labels[class_rows]),
                strict=True,
            )
        )
        rows = np.flatnonzero(enc.category >= 0)  # [K] rows with a category, in input order
        if not rows.size:
            return Prediction({}, {}, classes, warnings)
        cats = enc.category[rows]  # [K]
        ids = _pick(node_ids, rows)
        # zip stops at each category's own length: row k's padding never reaches its dict.
        dists = map(dict, map(zip, _pick(self._cat_affs, cats), self._distributions(enc, rows)))
        affordances = dict(zip(ids, dists, strict=True))
        categories = dict(zip(ids, _pick(self._cat_names, cats), strict=True))
        return Prediction(affordances, categories, classes, warnings)


def _pick(items: Sequence[T], index: np.ndarray) -> list[T]:
    """[items[i] for i in index], for an int array `index`."""
    return [items[i] for i in index.tolist()]
