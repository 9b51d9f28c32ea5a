"""Training the paper's GCN (v1): masked MSE of the per-category distributions on labelled
nodes, Adam with the paper's per-step learning-rate decay, in the shared loop (one process)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor, nn

from model.data.encoding import EncodedGraph
from model.nn.categories import category_mask, category_softmax
from model.nn.config import ModelConfig, TrainConfig
from model.nn.gcn import Adjacency, CECINet, normalized_adjacency
from model.taxonomy.taxonomy import Taxonomy
from model.training.loop import TrainingError, TrainResult, train_loop


@dataclass(slots=True)
class GraphBatch:
    """One graph, or the disjoint union of several, as tensors."""

    labels: Tensor  # int64 [N]
    category: Tensor  # int64 [N]: -1 for none
    target: Tensor  # float32 [N, A]
    has_target: Tensor  # bool [N]
    adj: Adjacency

    @classmethod
    def of(cls, enc: EncodedGraph, split: str) -> GraphBatch:
        if enc.target is None or enc.has_target is None:
            raise TrainingError(
                f"{split} graph {enc.scene_id!r} has no targets (encode with_targets)"
            )
        return cls(
            torch.as_tensor(enc.labels, dtype=torch.long),
            torch.as_tensor(enc.category, dtype=torch.long),
            torch.as_tensor(enc.target, dtype=torch.float32),
            torch.as_tensor(enc.has_target, dtype=torch.bool),
            normalized_adjacency(enc.edge_index, enc.num_nodes),
        )

    @classmethod
    def union(cls, parts: Sequence[GraphBatch]) -> GraphBatch:
        return cls(
            torch.cat([p.labels for p in parts]),
            torch.cat([p.category for p in parts]),
            torch.cat([p.target for p in parts]),
            torch.cat([p.has_target for p in parts]),
            Adjacency.union([p.adj for p in parts]),
        )


def masked_mse(
    probs: Tensor, target: Tensor, has_target: Tensor, cat_mask: Tensor, category: Tensor
) -> Tensor:
    """Mean squared error of probs, target [N, A] over rows with has_target [N], within each
    row's category (int64 [N]) slice of cat_mask [C, A]."""
    rows = has_target & (category >= 0)  # [N]
    mask = cat_mask[category.clamp(min=0)] & rows[:, None]  # [N, A]
    count = mask.sum()
    if count == 0:
        return probs.sum() * 0.0
    return ((probs - target) ** 2 * mask).sum() / count


def _graphs(graphs: Sequence[EncodedGraph], split: str) -> list[GraphBatch]:
    out = [GraphBatch.of(g, split) for g in graphs]
    if not out:
        raise TrainingError(f"{split} split is empty")
    if not any(bool(g.has_target.any()) for g in out):
        raise TrainingError(f"{split} split has no node with ground truth")
    return out


class GCNRecipe:
    """The GCN's part of the loop: its batches, loss and optimizer."""

    def __init__(
        self,
        train_graphs: Sequence[EncodedGraph],
        val_graphs: Sequence[EncodedGraph],
        taxonomy: Taxonomy,
        config: ModelConfig,
        train_config: TrainConfig,
    ):
        if config.num_labels != len(taxonomy.input_labels):
            raise TrainingError(
                f"ModelConfig.num_labels={config.num_labels}, taxonomy has "
                f"{len(taxonomy.input_labels)} input labels"
            )
        if config.num_outputs != taxonomy.num_outputs:
            raise TrainingError(
                f"ModelConfig.num_outputs={config.num_outputs}, taxonomy has "
                f"{taxonomy.num_outputs} outputs"
            )
        self.config, self.train_config = config, train_config
        self.train = _graphs(train_graphs, "train")
        self.val = GraphBatch.union(_graphs(val_graphs, "val"))
        self.num_train = len(self.train)
        self.cat_mask = category_mask([len(c.affordances) for c in taxonomy.categories.values()])

    def build(self) -> CECINet:
        return CECINet(self.config)

    def optimizer(
        self, net: CECINet
    ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler]:
        optimizer = torch.optim.Adam(net.parameters(), lr=self.train_config.lr)
        decay = self.train_config.lr_decay  # Keras' per-step decay: lr / (1 + decay * t)
        return optimizer, torch.optim.lr_scheduler.LambdaLR(
            optimizer, lambda step: 1.0 / (1.0 + decay * step)
        )

    def loss(self, model: nn.Module, b: GraphBatch) -> Tensor:
        """Masked MSE of one batch (in whatever mode the model is in)."""
        probs = category_softmax(model(b.labels, b.adj), b.category, self.cat_mask)  # [N, A]
        return masked_mse(probs, b.target, b.has_target, self.cat_mask, b.category)

    def batch_loss(
        self, model: nn.Module, batch: list[int], share: list[int], epoch: int
    ) -> Tensor:
        return self.loss(model, GraphBatch.union([self.train[i] for i in share]))

    @torch.no_grad()
    def val_loss(self, net: CECINet) -> float:
        net.eval()
        return float(self.loss(net, self.val))

    def finish(self, net: CECINet) -> None:
        pass


def train_gcn(
    train_graphs: Sequence[EncodedGraph],
    val_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    config: ModelConfig,
    train_config: TrainConfig,
    progress: bool = False,
) -> TrainResult[CECINet]:
    """Train the GCN from scratch; the model at its lowest validation loss. Raises
    TrainingError."""
    recipe = GCNRecipe(train_graphs, val_graphs, taxonomy, config, train_config)
    return train_loop(recipe, train_config, progress=progress)
