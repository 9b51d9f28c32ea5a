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
    """Optimisation settings. `lr_decay`: Keras-style lr_t = lr / (1 + lr_decay * t), t the
    optimizer steps taken (not weight decay)."""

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


UNKNOWN_MODES = ("drop", "input")


@dataclass(frozen=True, slots=True)
class ContextConfig:
    """The CECI v2 network (`model.nn.context.ContextNet`); stored in every v2 checkpoint."""

    num_labels: int = 48  # input labels: 45 classes + room + building + unknown
    num_classes: int = 45  # object classes, the first num_classes input labels
    num_outputs: int = 12  # concatenated affordance outputs over all categories (4 x 3)
    num_room_types: int = 10  # room types of model/taxonomy/room_types.toml
    category_sizes: tuple[int, ...] = (3, 3, 3, 3)  # affordances per category, in output order
    hidden: int = 96  # width of every hidden layer (chosen on validation, see README)
    dropout: float = 0.7  # after every hidden layer, in training (masks seeded per graph)
    unknown: str = "drop"  # UNKNOWN_MODES
    class_type_term: bool = False  # a learned logit per (class, room type, output) on success
    # composite room labels ("Tie: Bedroom & Office") read as the mean of their types; off: as
    # no type (as a network trained without it read them)
    composite_room_types: bool = False
    # the known outcomes of other objects (named sub-categories, inspections) as input
    evidence: bool = False

    def __post_init__(self) -> None:
        if min(self.num_labels, self.num_classes, self.num_outputs, self.hidden) < 1:
            raise ValueError(
                "ContextConfig: num_labels, num_classes, num_outputs and hidden must be >= 1"
            )
        if self.num_classes >= self.num_labels or self.num_room_types < 0:
            raise ValueError(
                "ContextConfig: num_classes must be < num_labels and num_room_types >= 0"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"ContextConfig.dropout must be in [0, 1), got {self.dropout}")
        if self.unknown not in UNKNOWN_MODES:
            raise ValueError(f"ContextConfig.unknown must be one of {UNKNOWN_MODES}")
        sizes = tuple(self.category_sizes)  # a checkpoint's JSON-like dict holds a list
        object.__setattr__(self, "category_sizes", sizes)
        if not all(isinstance(k, int) and k >= 1 for k in sizes) or sum(sizes) != self.num_outputs:
            raise ValueError(
                f"ContextConfig.category_sizes {list(sizes)} must be positive and sum to "
                f"num_outputs={self.num_outputs}"
            )

    @property
    def count_columns(self) -> int:
        """Classes counted per room and building: the classes, plus `unknown` in `input` mode."""
        return self.num_classes + (self.unknown == "input")


@dataclass(frozen=True, slots=True)
class ContextTrainConfig:
    """Optimisation of the v2 network (`model.training.context`)."""

    epochs: int = 200  # maximum epochs
    lr: float = 1e-3  # AdamW learning rate
    weight_decay: float = 1e-4  # AdamW decoupled weight decay
    batch_size: int = 64  # graphs per optimizer step (over all processes together)
    patience: int = 25  # stop after this many epochs without a better validation loss
    seed: int = 0  # seeds the weights, the batch order, dropout and room-type dropout
    threads: int = 1  # torch intra-op threads per process
    room_type_dropout: float = 0.5  # chance that a training room's type is hidden, per epoch
    room_weight: float = 1.0  # weight of the room-level loss
    folds: int = 5  # scene folds for the out-of-fold calibration data (0: no calibration)
    precision: str = "float64"  # training arithmetic; float64 keeps DDP runs equal
    # with an evidence network: the chance a graph copy reveals no object's truth in an epoch
    # (else a fraction uniform in [0, 1] of its labelled objects)
    reveal_none: float = 0.5

    def __post_init__(self) -> None:
        if min(self.epochs, self.batch_size, self.patience, self.threads) < 1:
            raise ValueError(
                "ContextTrainConfig: epochs, batch_size, patience and threads must be >= 1"
            )
        if self.lr <= 0 or self.weight_decay < 0 or self.room_weight < 0:
            raise ValueError(
                "ContextTrainConfig: lr must be > 0, weight_decay and room_weight >= 0"
            )
        if not 0.0 <= self.room_type_dropout <= 1.0:
            raise ValueError("ContextTrainConfig.room_type_dropout must be within [0, 1]")
        if not 0.0 <= self.reveal_none <= 1.0:
            raise ValueError("ContextTrainConfig.reveal_none must be within [0, 1]")
        if self.precision not in ("float64", "float32"):
            raise ValueError("ContextTrainConfig.precision must be 'float64' or 'float32'")
        if self.folds == 1 or self.folds < 0:
            raise ValueError("ContextTrainConfig.folds must be 0 (no calibration) or >= 2")
