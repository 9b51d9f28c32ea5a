"""Inference on scene graphs with a trained CECI checkpoint: `Predictor.predict(graph)`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from model.checkpoint import CheckpointError, file_sha256, load_checkpoint
from model.encoding import EncodedGraph, encode_graph
from model.network import CECINet, category_mask, graph_data, predict
from model.paths import DEFAULT_CHECKPOINT
from model.raw_mapping import RawMapping, load_raw_mapping
from model.scene_graph import Layer, SceneGraph
from model.taxonomy import Taxonomy, load_taxonomy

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
    """A loaded checkpoint plus the taxonomy and raw mapping used to encode graphs."""

    def __init__(
        self,
        model: CECINet,
        taxonomy: Taxonomy,
        mapping: RawMapping,
        info: ModelInfo,
        threads: int | None = None,
    ):
        self.model = model.eval()
        self.taxonomy = taxonomy
        self.mapping = mapping
        self.info = info
        self.threads = threads
        self._cat_mask = category_mask(list(taxonomy.output_slices.values()), taxonomy.num_outputs)
        self._cat_names = list(taxonomy.categories)

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path = DEFAULT_CHECKPOINT,
        taxonomy: Taxonomy | None = None,
        mapping: RawMapping | None = None,
    ) -> Predictor:
        """Load a checkpoint (default: the shipped one). Raises CheckpointError."""
        tax = taxonomy or load_taxonomy()
        ckpt = load_checkpoint(path, tax)
        info = ModelInfo(name=ckpt.name, version=ckpt.version, sha256=file_sha256(path))
        return cls(ckpt.model, tax, mapping or load_raw_mapping(taxonomy=tax), info)

    def forward_probs(self, enc: EncodedGraph) -> np.ndarray:
        """The whole forward pass: encoded graph → float64 [N, A] per-category distributions.

        This is the one place that runs the network, so a faster inference path can replace it.
        """
        if self.threads is not None:
            torch.set_num_threads(self.threads)
        probs = predict(self.model, graph_data(enc), self._cat_mask)  # [N, A]
        return probs.to(torch.float64).numpy()

    def predict(self, graph: SceneGraph) -> Prediction:
        """Affordance distributions for every node whose class has an affordance category."""
        enc = encode_graph(graph, self.taxonomy, self.mapping, with_targets=False)
        warnings = [*graph.warnings, *enc.warnings]
        classes: dict[str, str] = {}
        n_classes = len(self.taxonomy.classes)
        for nid, label in zip(enc.node_ids, enc.labels.tolist(), strict=True):
            if label < n_classes and graph.node(nid).layer is Layer.OBJECT:
                classes[nid] = self.taxonomy.classes[label]
        affordances: dict[str, dict[str, float]] = {}
        categories: dict[str, str] = {}
        if enc.num_nodes and bool((enc.category >= 0).any()):
            probs = self.forward_probs(enc)  # [N, A]
            slices = list(self.taxonomy.output_slices.values())
            for i, nid in enumerate(enc.node_ids):
                c = int(enc.category[i])
                if c < 0:
                    continue
                name = self._cat_names[c]
                affs = self.taxonomy.categories[name].affordances
                row = probs[i, slices[c]]
                affordances[nid] = {a: float(p) for a, p in zip(affs, row, strict=True)}
                categories[nid] = name
        return Prediction(affordances, categories, classes, warnings)
