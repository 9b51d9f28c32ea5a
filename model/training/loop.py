"""The one training loop of both networks, in one process or under `torchrun`."""

from __future__ import annotations

import copy
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Generic, Protocol, TypeVar

import numpy as np
import torch
from torch import Tensor, nn
from tqdm import tqdm

from model.nn.checkpoint import stop_summary
from model.nn.config import ContextTrainConfig, TrainConfig
from model.training.distributed import Process

NetT = TypeVar("NetT", bound=nn.Module)


class TrainingError(ValueError):
    """The training data cannot be used; the message says which split and why."""


class Recipe(Protocol[NetT]):
    """What one network brings to the loop."""

    num_train: int  # training graphs

    def build(self) -> NetT:
        """A fresh network (after the loop seeds torch)."""
        ...

    def optimizer(
        self, net: NetT
    ) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.LRScheduler | None]:
        """The optimizer, and a scheduler stepped after every optimizer step (or None)."""
        ...

    def batch_loss(
        self, model: nn.Module, batch: list[int], share: list[int], epoch: int
    ) -> Tensor:
        """The loss of graphs `share` of `batch` (this process's), in training mode; `model` is
        the network, or DDP around it."""
        ...

    def val_loss(self, net: NetT) -> float:
        """The validation loss, in eval mode."""
        ...

    def finish(self, net: NetT) -> None:
        """Called on the best network before it is returned (e.g. to set its serving dtype)."""
        ...


@dataclass(slots=True)
class EpochRecord:
    epoch: int  # 1-based
    train_loss: float
    val_loss: float


@dataclass(slots=True)
class TrainResult(Generic[NetT]):
    """The network restored to its best validation epoch, in eval mode, and how training went."""

    model: NetT
    best_epoch: int
    best_val_loss: float
    epochs_run: int
    wall_s: float
    history: list[EpochRecord] = field(default_factory=list)
    max_epochs: int = 0  # the schedule's epochs
    patience: int = 0  # the schedule's patience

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


def train_loop(
    recipe: Recipe[NetT],
    schedule: TrainConfig | ContextTrainConfig,
    process: Process | None = None,
    progress: bool = False,
    desc: str = "train",
) -> TrainResult[NetT]:
    """Train `recipe`'s network from scratch; return it at its lowest validation loss."""
    proc = process or Process.single()
    start = time.perf_counter()
    torch.manual_seed(schedule.seed)
    torch.set_num_threads(schedule.threads)
    net = recipe.build()
    model = proc.wrap(net)
    optimizer, scheduler = recipe.optimizer(net)
    history: list[EpochRecord] = []
    best_val, best_epoch, best_state = float("inf"), 0, copy.deepcopy(net.state_dict())
    # Counted by hand: a bar that wraps the range would still show epoch-1 after an early break.
    show = progress and proc.is_main
    bar = tqdm(total=schedule.epochs, desc=desc, disable=not show, unit="ep")
    n, size = recipe.num_train, schedule.batch_size
    for epoch in range(1, schedule.epochs + 1):
        net.train()
        seeds = np.random.SeedSequence([schedule.seed, epoch])
        order = np.random.default_rng(seeds).permutation(n).tolist()
        total, steps = 0.0, 0
        for lo in range(0, n, size):
            batch = order[lo : lo + size]
            optimizer.zero_grad()
            loss = recipe.batch_loss(model, batch, proc.share(batch), epoch)
            (loss * proc.world_size).backward()
            optimizer.step()
            if scheduler is not None:
                scheduler.step()
            total += proc.sum_scalar(float(loss.detach()))
            steps += 1
        train_loss = total / max(steps, 1)
        val_loss = recipe.val_loss(net)
        history.append(EpochRecord(epoch, train_loss, val_loss))
        if val_loss < best_val:
            best_val, best_epoch = val_loss, epoch
            best_state = copy.deepcopy(net.state_dict())
        bar.set_postfix(
            train=f"{train_loss:.5f}", val=f"{val_loss:.5f}", best=f"{best_val:.5f}", refresh=False
        )
        bar.update(1)
        if epoch - best_epoch >= schedule.patience:
            break
    bar.close()
    net.load_state_dict(best_state)
    recipe.finish(net)
    net.eval()
    result = TrainResult(
        model=net,
        best_epoch=best_epoch,
        best_val_loss=best_val,
        epochs_run=len(history),
        wall_s=time.perf_counter() - start,
        history=history,
        max_epochs=schedule.epochs,
        patience=schedule.patience,
    )
    if show:
        print(f"{desc}: {result.stop_summary()}", file=sys.stderr)
    return result


def sweep(
    train_one: Callable[[int, float], TrainResult[NetT]],
    hiddens: Sequence[int],
    dropouts: Sequence[float],
) -> list[dict[str, float | int]]:
    """Train once per (hidden, dropout) pair (`train_one(hidden, dropout)`); each run's best
    validation loss and wall time in seconds (`wall_s`)."""
    rows: list[dict[str, float | int]] = []
    for hidden in hiddens:
        for dropout in dropouts:
            result = train_one(hidden, dropout)
            rows.append(
                {
                    "hidden": hidden,
                    "dropout": dropout,
                    **result.val_metrics(),
                    "wall_s": round(result.wall_s, 1),
                }
            )
    return rows
