"""Hyper-parameters of the CECI network and its training, as typed dataclasses with defaults."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ModelConfig:
    """Everything needed to rebuild the network; stored in every checkpoint."""

    num_labels: int = 48  # one-hot input size: 45 classes + room + building + unknown
    num_outputs: int = 12  # concatenated affordance outputs over all categories (4 x 3)
    hidden: int = 32  # width of every hidden GCN layer (chosen on validation, see reports/)
    layers: int = 9  # GCNConv layers, as in the paper
    dropout: float = 0.3  # dropout after every layer but the last (chosen on validation)

    def __post_init__(self) -> None:
        if self.layers < 1:
            raise ValueError(f"ModelConfig.layers must be >= 1, got {self.layers}")
        if self.hidden < 1 or self.num_labels < 1 or self.num_outputs < 1:
            raise ValueError("ModelConfig: hidden, num_labels and num_outputs must be >= 1")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"ModelConfig.dropout must be in [0, 1), got {self.dropout}")


@dataclass(frozen=True, slots=True)
class TrainConfig:
    """Optimisation settings.

    `lr_decay` is read as Keras-style per-step decay of the learning rate,
    lr_t = lr / (1 + lr_decay * t), with t the number of optimizer steps taken so far
    (the paper's "learning rate decay of 5e-6" is Keras' `decay` argument). It is not weight decay.
    """

    epochs: int = 60  # maximum epochs (the paper: 5000); sized for <= 30 min on 2 CPU cores
    lr: float = 0.01  # Adam learning rate, as in the paper
    lr_decay: float = 5e-6  # per-step decay: lr_t = lr / (1 + lr_decay * t)
    batch_size: int = 50  # graphs per batch, as in the paper
    patience: int = 15  # stop after this many epochs without a better validation loss
    seed: int = 0  # seeds torch, numpy and the batch shuffling
    threads: int = 1  # torch intra-op threads; 1 is fastest on a shared 2-core box (measured)

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.patience < 1 or self.threads < 1:
            raise ValueError("TrainConfig: epochs, batch_size, patience and threads must be >= 1")
        if self.lr <= 0 or self.lr_decay < 0:
            raise ValueError("TrainConfig: lr must be > 0 and lr_decay >= 0")
