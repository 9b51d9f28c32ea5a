"""Training the CECI network: masked MSE on ground-truth nodes, Adam, early stopping on validation."""

from __future__ import annotations

import copy
import random
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np
import torch
from torch import Tensor
from torch_geometric.data import Batch, Data
from torch_geometric.loader import DataLoader
from tqdm import tqdm

from model.data.encoding import EncodedGraph
from model.nn.config import ModelConfig, TrainConfig
from model.nn.network import CECINet, category_mask, category_softmax, graph_data, one_hot_labels
from model.taxonomy.taxonomy import Taxonomy


class TrainingError(ValueError):
    """The training data cannot be used; the message says which split and why."""


@dataclass(slots=True)
class EpochRecord:
    epoch: int  # 1-based
    train_loss: float
    val_loss: float


NetT = TypeVar("NetT", bound=torch.nn.Module)


@dataclass(slots=True)
class TrainResult(Generic[NetT]):
    """The network restored to its best validation epoch, and how training went (for either
    network: `TrainResult[CECINet]`, `TrainResult[ContextNet]`)."""

    model: NetT
    best_epoch: int
    best_val_loss: float
    epochs_run: int
    wall_s: float
    history: list[EpochRecord] = field(default_factory=list)
    max_epochs: int = 0  # TrainConfig.epochs
    patience: int = 0  # TrainConfig.patience

    @property
    def stopped_early(self) -> bool:
        """Whether early stopping ended training before `max_epochs`."""
        return self.epochs_run < self.max_epochs

    def val_metrics(self) -> dict[str, float | int]:
        """The best epoch's losses and where training stopped; deterministic for a given seed
        and data (no wall time), so the checkpoint that stores them is too."""
        best = self.history[self.best_epoch - 1]
        return {
            "val_loss": self.best_val_loss,
            "train_loss": best.train_loss,
            "best_epoch": self.best_epoch,
            "epochs_run": self.epochs_run,
        }

    def stop_summary(self) -> str:
        """One line on why training ended, e.g. `early stop at epoch 27 (best 12, patience 15)`."""
        return stop_summary(self.best_epoch, self.epochs_run, self.max_epochs, self.patience)


def stop_summary(best_epoch: int, epochs_run: int, max_epochs: int, patience: int) -> str:
    """`early stop at epoch 27 (best 12, patience 15)`, or `ran all 60 epochs (best 41)`."""
    if epochs_run < max_epochs:
        return f"early stop at epoch {epochs_run} (best {best_epoch}, patience {patience})"
    return f"ran all {max_epochs} epochs (best {best_epoch})"


def seed_everything(seed: int, threads: int) -> None:
    """Seed python, numpy and torch and fix torch's thread count."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    torch.set_num_threads(threads)


def masked_mse(
    probs: Tensor, target: Tensor, has_target: Tensor, cat_mask: Tensor, category: Tensor
) -> Tensor:
    """Mean squared error over the category slice of nodes with ground truth.

    probs, target: [N, A]; has_target: bool [N]; category: int64 [N]; cat_mask: bool [C, A].
    """
    rows = has_target & (category >= 0)  # [N]
    mask = cat_mask[category.clamp(min=0)] & rows[:, None]  # [N, A]
    count = mask.sum()
    if count == 0:
        return probs.sum() * 0.0
    return ((probs - target) ** 2 * mask).sum() / count


def _to_data(graphs: Sequence[EncodedGraph], split: str) -> list[Data]:
    out: list[Data] = []
    for g in graphs:
        if g.target is None or g.has_target is None:
            raise TrainingError(
                f"{split} graph {g.scene_id!r} has no targets (encode with_targets)"
            )
        out.append(graph_data(g))
    if not out:
        raise TrainingError(f"{split} split is empty")
    if not any(bool(d.has_target.any()) for d in out):
        raise TrainingError(f"{split} split has no node with ground truth")
    return out


def batch_loss(model: CECINet, batch: Data, cat_mask: Tensor) -> Tensor:
    """Masked MSE of one batch (in whatever mode the model is in)."""
    x = one_hot_labels(batch.labels, model.config.num_labels)  # [N, num_labels]
    probs = category_softmax(model(x, batch.edge_index), batch.category, cat_mask)  # [N, A]
    return masked_mse(probs, batch.target, batch.has_target, cat_mask, batch.category)


@torch.no_grad()
def eval_loss(model: CECINet, batches: Sequence[Data], cat_mask: Tensor) -> float:
    """Masked MSE over all ground-truth entries of pre-built batches, in eval mode."""
    model.eval()
    total, count = 0.0, 0
    for b in batches:
        rows = b.has_target & (b.category >= 0)
        n = int((cat_mask[b.category.clamp(min=0)] & rows[:, None]).sum())
        if n:
            total += float(batch_loss(model, b, cat_mask)) * n
            count += n
    return total / max(count, 1)


def train(
    train_graphs: Sequence[EncodedGraph],
    val_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    model_config: ModelConfig,
    train_config: TrainConfig,
    progress: bool = False,
) -> TrainResult[CECINet]:
    """Train from scratch; return the model at its lowest validation loss.

    With `progress`, a bar counts epochs up to `train_config.epochs` on stderr and closes with
    `TrainResult.stop_summary()` (early stopping usually ends it before the last epoch).
    """
    if model_config.num_labels != len(taxonomy.input_labels):
        raise TrainingError(
            f"ModelConfig.num_labels={model_config.num_labels}, taxonomy has "
            f"{len(taxonomy.input_labels)} input labels"
        )
    if model_config.num_outputs != taxonomy.num_outputs:
        raise TrainingError(
            f"ModelConfig.num_outputs={model_config.num_outputs}, taxonomy has "
            f"{taxonomy.num_outputs} outputs"
        )
    start = time.perf_counter()
    seed_everything(train_config.seed, train_config.threads)
    train_data = _to_data(train_graphs, "train")
    val_data = _to_data(val_graphs, "val")
    val_batches = [
        Batch.from_data_list(val_data[i : i + train_config.batch_size])
        for i in range(0, len(val_data), train_config.batch_size)
    ]
    cat_mask = category_mask(list(taxonomy.output_slices.values()), taxonomy.num_outputs)
    model = CECINet(model_config)
    optimizer = torch.optim.Adam(model.parameters(), lr=train_config.lr)
    decay = train_config.lr_decay
    scheduler = torch.optim.lr_scheduler.LambdaLR(
        optimizer, lambda step: 1.0 / (1.0 + decay * step)
    )
    generator = torch.Generator().manual_seed(train_config.seed)
    loader = DataLoader(
        train_data, batch_size=train_config.batch_size, shuffle=True, generator=generator
    )
    history: list[EpochRecord] = []
    best_val, best_epoch, best_state = float("inf"), 0, copy.deepcopy(model.state_dict())
    # Counted by hand: a bar that wraps the range would still show epoch-1 after an early break.
    bar = tqdm(total=train_config.epochs, desc="train", disable=not progress, unit="ep")
    for epoch in range(1, train_config.epochs + 1):
        model.train()
        total, steps = 0.0, 0
        for batch in loader:
            optimizer.zero_grad()
            loss = batch_loss(model, batch, cat_mask)
            loss.backward()
            optimizer.step()
            scheduler.step()
            total += float(loss.detach())
            steps += 1
        train_loss = total / max(steps, 1)
        val_loss = eval_loss(model, val_batches, cat_mask)
        history.append(EpochRecord(epoch, train_loss, val_loss))
        if val_loss < best_val:
            best_val, best_epoch = val_loss, epoch
            best_state = copy.deepcopy(model.state_dict())
        bar.set_postfix(
            train=f"{train_loss:.5f}", val=f"{val_loss:.5f}", best=f"{best_val:.5f}", refresh=False
        )
        bar.update(1)
        if epoch - best_epoch >= train_config.patience:
            break
    bar.close()
    model.load_state_dict(best_state)
    model.eval()
    result = TrainResult(
        model=model,
        best_epoch=best_epoch,
        best_val_loss=best_val,
        epochs_run=len(history),
        wall_s=time.perf_counter() - start,
        history=history,
        max_epochs=train_config.epochs,
        patience=train_config.patience,
    )
    if progress:
        print(f"train: {result.stop_summary()}", file=sys.stderr)
    return result


def sweep(
    train_graphs: Sequence[EncodedGraph],
    val_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    base: ModelConfig,
    train_config: TrainConfig,
    hiddens: Sequence[int],
    dropouts: Sequence[float],
    progress: bool = False,
) -> list[dict[str, float | int]]:
    """Train once per (hidden, dropout) pair; return each run's best validation loss (and its
    wall time in seconds, `wall_s`)."""
    rows: list[dict[str, float | int]] = []
    for hidden in hiddens:
        for dropout in dropouts:
            cfg = ModelConfig(
                num_labels=base.num_labels,
                num_outputs=base.num_outputs,
                hidden=hidden,
                layers=base.layers,
                dropout=dropout,
            )
            result = train(train_graphs, val_graphs, taxonomy, cfg, train_config, progress)
            rows.append(
                {
                    "hidden": hidden,
                    "dropout": dropout,
                    **result.val_metrics(),
                    "wall_s": round(result.wall_s, 1),
                }
            )
    return rows
