"""Training the v2 network (`model.nn.context.ContextNet`) in the shared loop, in one process
or under DDP."""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from model.data.encoding import EncodedGraph
from model.nn.categories import category_log_softmax, category_mask
from model.nn.config import ContextConfig, ContextTrainConfig
from model.nn.context import (
    DROPOUT_SITES,
    ContextInputs,
    ContextNet,
    ContextOutputs,
    LabelLayout,
    collate,
    context_inputs,
)
from model.nn.evidence import KnownOutcomes, reveal_truth
from model.taxonomy.taxonomy import Taxonomy
from model.training.distributed import Process
from model.training.loop import TrainingError, TrainResult, train_loop

LOSS_PARTS = ("distribution", "success", "room")
PRECISIONS = {"float64": torch.float64, "float32": torch.float32}


@dataclass(slots=True)
class GraphItem:
    """One training graph: the network's inputs (every object with a category, as served: the
    room estimate sums over them) and the targets of the labelled ones."""

    inputs: ContextInputs
    dist_target: np.ndarray  # float32 [M, A]: ground-truth distribution; 0 rows: unlabelled
    success_target: np.ndarray  # float32 [M, A]: 1 where the object affords it
    success_mask: np.ndarray  # bool [M, A]: a labelled object's category slice
    room_target: np.ndarray  # float32 [R, A]
    room_mask: np.ndarray  # bool [R, A]: where the room-level truth is known
    labelled: np.ndarray  # bool [M]: objects with ground truth

    @property
    def counts(self) -> tuple[int, int, int]:
        """Loss terms this graph adds: (objects, object-affordance pairs, room outputs)."""
        return int(self.labelled.sum()), int(self.success_mask.sum()), int(self.room_mask.sum())

    def revealed(self, fraction: float, rng: np.random.Generator) -> KnownOutcomes:
        """Each labelled object's truth made known with probability `fraction`."""
        return reveal_truth(self.labelled, self.success_target, self.success_mask, fraction, rng)


def prepare(
    graphs: Sequence[EncodedGraph], taxonomy: Taxonomy, config: ContextConfig, split: str
) -> list[GraphItem]:
    """The graphs as training items. Raises TrainingError."""
    layout = LabelLayout.of(taxonomy)
    cat_mask = category_mask(config.category_sizes).numpy()  # bool [C, A]
    items: list[GraphItem] = []
    for g in graphs:
        if g.target is None or g.has_target is None:
            raise TrainingError(
                f"{split} graph {g.scene_id!r} has no targets (encode with_targets)"
            )
        x = context_inputs(g, layout, config)
        labelled = g.has_target[x.obj_rows].astype(bool)  # [M]
        dist = np.where(labelled[:, None], g.target[x.obj_rows], 0).astype(np.float32)  # [M, A]
        mask = cat_mask[x.obj_cat] & labelled[:, None]  # [M, A]
        if g.room_target is not None and g.has_room_target is not None:
            room_t = g.room_target[x.room_rows].astype(np.float32)  # [R, A]
            room_m = g.has_room_target[x.room_rows].astype(bool)  # [R, A]
        else:
            room_t = np.zeros((len(x.room_rows), taxonomy.num_outputs), np.float32)
            room_m = np.zeros(room_t.shape, dtype=bool)
        success = (dist > 0).astype(np.float32)
        items.append(GraphItem(x, dist, success, mask, room_t, room_m, labelled))
    if not items:
        raise TrainingError(f"{split} split is empty")
    if not any(i.labelled.any() for i in items):
        raise TrainingError(f"{split} split has no node with ground truth")
    return items


@dataclass(slots=True)
class Batch:
    """Collated items plus their targets, as tensors."""

    inputs: ContextInputs
    dist_target: Tensor
    success_target: Tensor
    success_mask: Tensor
    room_target: Tensor
    room_mask: Tensor
    masks: dict[str, Tensor] | None


def graph_rng(seed: int, epoch: int, graph: int) -> np.random.Generator:
    """The generator of one graph's dropout and room-type dropout in one epoch."""
    return np.random.default_rng(np.random.SeedSequence([seed, epoch, graph]))


@dataclass(frozen=True, slots=True)
class Reveal:
    """Which labelled objects' truth a batch shows as known outcomes. In training (`epoch`
    given): per graph, none with probability `none`, else a fraction drawn uniformly from
    [0, 1]; otherwise each object with probability `fraction`, seeded by `seed` and the graph."""

    category_sizes: tuple[int, ...]
    none: float = 0.25
    fraction: float = 0.0
    seed: int = 0

    def outcomes(
        self, item: GraphItem, index: int, rng: np.random.Generator | None
    ) -> KnownOutcomes:
        if rng is not None:
            fraction = 0.0 if rng.random() < self.none else float(rng.random())
        else:
            fraction = self.fraction
            rng = np.random.default_rng(np.random.SeedSequence([self.seed, index, 7]))
        return item.revealed(fraction, rng)


def make_batch(
    items: Sequence[GraphItem],
    indices: Sequence[int],
    hidden: int,
    *,
    epoch: int | None = None,
    seed: int = 0,
    dropout: float = 0.0,
    room_type_dropout: float = 0.0,
    hide_room_types: bool = False,
    reveal: Reveal | None = None,
) -> Batch:
    """Collate `items[indices]`. With `epoch`, draw each graph's dropout masks, hidden room
    types and revealed objects from `graph_rng(seed, epoch, index)`; `hide_room_types` hides
    all room types; without `reveal`, no object's outcome is known."""
    inputs_list: list[ContextInputs] = []
    masks: dict[str, list[np.ndarray]] = {s: [] for s in DROPOUT_SITES}
    for i in indices:
        x = items[i].inputs
        room_type = x.room_type
        rng = graph_rng(seed, epoch, i) if epoch is not None else None
        if hide_room_types:
            room_type = np.full_like(room_type, -1)
        elif rng is not None and (room_type_dropout > 0 or dropout > 0):
            hide = rng.random(len(room_type)) < room_type_dropout  # [R]
            room_type = np.where(hide, -1, room_type)
            if dropout > 0:
                keep = 1.0 - dropout
                rows = {"building": len(x.bldg_rows), "room1": len(x.room_rows)}
                rows |= {"room2": len(x.room_rows), "object1": len(x.obj_rows)}
                rows |= {"object2": len(x.obj_rows)}
                for site in DROPOUT_SITES:
                    draw = rng.random((rows[site], hidden)) < keep
                    masks[site].append(draw.astype(np.float32) / np.float32(keep))
        if reveal is not None:
            x = x.with_outcomes(reveal.outcomes(items[i], i, rng), reveal.category_sizes)
        if room_type is not x.room_type:
            x = copy.copy(x)
            x.room_type = room_type
        inputs_list.append(x)
    picked = [items[i] for i in indices]
    a = items[0].room_target.shape[1]  # outputs (an empty share of a batch has none)
    use_masks = epoch is not None and dropout > 0

    def cat(name: str, width: int | None = None) -> Tensor:
        parts = [getattr(p, name) for p in picked]
        if not parts:
            return torch.zeros((0, width) if width else (0,))
        return torch.as_tensor(np.concatenate(parts))

    return Batch(
        inputs=collate(inputs_list) if inputs_list else empty_inputs(items[0].inputs),
        dist_target=cat("dist_target", a),
        success_target=cat("success_target", a),
        success_mask=cat("success_mask", a).bool(),
        room_target=cat("room_target", a),
        room_mask=cat("room_mask", a).bool(),
        masks={s: torch.as_tensor(np.concatenate(m)) for s, m in masks.items()}
        if use_masks and inputs_list
        else None,
    )


def empty_inputs(like: ContextInputs) -> ContextInputs:
    """Inputs of no graph with the feature widths of `like` (a rank with no share of a batch)."""
    z = np.zeros(0, np.int64)
    f = like.room_x.shape[1]
    empty = np.zeros((0, f), np.float32)
    extra = np.zeros((0, like.room_type_extra.shape[1]), np.int64)
    return ContextInputs(z, z, z, empty, empty.copy(), z, extra, z, z, z, z, z)


def loss_sums(out: ContextOutputs, batch: Batch, cat_mask: Tensor) -> dict[str, Tensor]:
    """The three losses summed (not averaged) over the batch's rows."""
    cat = torch.as_tensor(batch.inputs.obj_cat)
    dtype = out.success.dtype
    logp = category_log_softmax(out.distribution, cat, cat_mask)  # [M, A]
    dist = -(batch.dist_target.to(dtype) * logp).sum()
    success_t, room_t = batch.success_target.to(dtype), batch.room_target.to(dtype)
    bce = F.binary_cross_entropy_with_logits(out.success, success_t, reduction="none")
    success = (bce * batch.success_mask).sum()
    room_bce = F.binary_cross_entropy_with_logits(out.room, room_t, reduction="none")
    room = (room_bce * batch.room_mask).sum()
    return {"distribution": dist, "success": success, "room": room}


def combine(sums: dict[str, Tensor], counts: Sequence[int], room_weight: float) -> Tensor:
    """Sum of the three means: each sum divided by its count (a sum over no rows is 0, and
    every term stays in the autograd graph, as DDP needs)."""
    weights = (1.0, 1.0, room_weight)
    parts = [
        sums[name] * (w / max(c, 1)) for name, c, w in zip(LOSS_PARTS, counts, weights, strict=True)
    ]
    return parts[0] + parts[1] + parts[2]


def batch_counts(items: Sequence[GraphItem], indices: Sequence[int]) -> tuple[int, int, int]:
    """The loss counts of a whole batch (every process computes them from the data alone)."""
    c = np.zeros(3, dtype=np.int64)
    for i in indices:
        c += items[i].counts
    return int(c[0]), int(c[1]), int(c[2])


# Validation reveals these fractions of the labelled objects (a network without evidence: none).
VAL_REVEALED = (0.0, 0.3)


def reveals(
    config: ContextConfig, fractions: Sequence[float] = VAL_REVEALED
) -> list[Reveal | None]:
    """The fixed reveals a network is validated (and calibrated) with."""
    if not config.evidence:
        return [None]
    return [Reveal(config.category_sizes, fraction=f) for f in fractions]


@torch.no_grad()
def evaluate_loss(
    net: ContextNet, items: Sequence[GraphItem], cat_mask: Tensor, room_weight: float
) -> float:
    """Validation loss in eval mode: the mean of the loss with room types and without, at each
    of `VAL_REVEALED` (revealed objects scored too: their own truth is not their input)."""
    net.eval()
    idx = list(range(len(items)))
    counts = batch_counts(items, idx)
    losses = []
    for shown in reveals(net.config):
        for hide in (False, True):
            batch = make_batch(items, idx, net.config.hidden, hide_room_types=hide, reveal=shown)
            out = net(batch.inputs)
            losses.append(float(combine(loss_sums(out, batch, cat_mask), counts, room_weight)))
    return float(np.mean(losses))


class ContextRecipe:
    """The v2 network's part of the loop: its batches (dropout and room-type dropout drawn per
    graph), loss and optimizer."""

    def __init__(
        self,
        train_items: Sequence[GraphItem],
        val_items: Sequence[GraphItem],
        config: ContextConfig,
        train_config: ContextTrainConfig,
    ):
        self.train, self.val = train_items, val_items
        self.config, self.train_config = config, train_config
        self.num_train = len(train_items)
        self.cat_mask = category_mask(config.category_sizes)  # bool [C, A]

    def build(self) -> ContextNet:
        return ContextNet(self.config).to(PRECISIONS[self.train_config.precision])

    def optimizer(self, net: ContextNet) -> tuple[torch.optim.Optimizer, None]:
        tc = self.train_config
        return torch.optim.AdamW(net.parameters(), lr=tc.lr, weight_decay=tc.weight_decay), None

    def batch_loss(
        self, model: nn.Module, batch: list[int], share: list[int], epoch: int
    ) -> Tensor:
        tc = self.train_config
        b = make_batch(
            self.train,
            share,
            self.config.hidden,
            epoch=epoch,
            seed=tc.seed,
            dropout=self.config.dropout,
            room_type_dropout=tc.room_type_dropout,
            reveal=Reveal(self.config.category_sizes, none=tc.reveal_none)
            if self.config.evidence
            else None,
        )
        out = model(b.inputs, b.masks)
        counts = batch_counts(self.train, batch)  # the whole batch's: every rank knows them
        return combine(loss_sums(out, b, self.cat_mask), counts, tc.room_weight)

    def val_loss(self, net: ContextNet) -> float:
        return evaluate_loss(net, self.val, self.cat_mask, self.train_config.room_weight)

    def finish(self, net: ContextNet) -> None:
        net.float()  # served in float32


def train_context(
    train_items: Sequence[GraphItem],
    val_items: Sequence[GraphItem],
    config: ContextConfig,
    train_config: ContextTrainConfig,
    process: Process | None = None,
    progress: bool = False,
    desc: str = "train",
) -> TrainResult[ContextNet]:
    """Train from scratch on prepared items; the model at its lowest validation loss."""
    recipe = ContextRecipe(train_items, val_items, config, train_config)
    return train_loop(recipe, train_config, process, progress, desc)
