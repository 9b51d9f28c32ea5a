"""The whole v2 training run: K scene-fold models for calibration data, then the final model."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from model.data.encoding import EncodedGraph
from model.nn.config import ContextConfig, ContextTrainConfig
from model.nn.context import ContextNet
from model.taxonomy.taxonomy import Taxonomy
from model.training.calibration import (
    HEADS,
    HeadCalibration,
    OutOfFold,
    calibrate_head,
    scene_folds,
)
from model.training.context import GraphItem, make_batch, prepare, reveals, train_context
from model.training.distributed import Process
from model.training.loop import TrainingError, TrainResult


@dataclass(slots=True)
class CalibratedResult:
    """The final (calibrated) network, its training, the fold runs and the calibration."""

    model: ContextNet
    final: TrainResult[ContextNet]
    calibration: dict[str, HeadCalibration] = field(default_factory=dict)
    folds: list[dict[str, Any]] = field(default_factory=list)
    wall_s: float = 0.0

    def val_metrics(self) -> dict[str, Any]:
        """What the checkpoint records of training: deterministic (no wall time)."""
        return {**self.final.val_metrics(), "folds": list(self.folds)}

    def calibration_dict(self) -> dict[str, Any]:
        return {head: c.to_dict() for head, c in self.calibration.items()}

    def stop_summary(self) -> str:
        return self.final.stop_summary()


def complete_rows(graphs: Sequence[EncodedGraph]) -> list[int]:
    """The first graph of each scene: the complete one (the dataset puts its copies after it)."""
    seen: set[str] = set()
    out = []
    for i, g in enumerate(graphs):
        if g.scene_id not in seen:
            seen.add(g.scene_id)
            out.append(i)
    return out


@torch.no_grad()
def out_of_fold(
    net: ContextNet,
    items: Sequence[GraphItem],
    object_rows: Sequence[int],
    room_rows: Sequence[int],
    fold: int,
) -> dict[str, OutOfFold]:
    """Raw success logits of `object_rows`' labelled objects and room logits of `room_rows`'
    rooms, with room types shown and hidden, at each validation reveal (objects whose truth is
    shown are left out)."""
    net.eval()
    parts: dict[str, list[OutOfFold]] = {h: [] for h in HEADS}
    for shown in reveals(net.config):
        for hide in (False, True):
            if object_rows:
                b = make_batch(
                    items, list(object_rows), net.config.hidden, hide_room_types=hide, reveal=shown
                )
                z = net(b.inputs).success.double().numpy()
                mask = b.success_mask.numpy()
                if b.inputs.obj_known is not None:
                    mask = mask & ~b.inputs.obj_known.any(axis=1, keepdims=True)
                parts["success"].append(
                    OutOfFold(
                        z,
                        b.success_target.double().numpy(),
                        mask,
                        np.full(len(z), fold, np.int64),
                    )
                )
            if room_rows:
                b = make_batch(
                    items, list(room_rows), net.config.hidden, hide_room_types=hide, reveal=shown
                )
                z = net(b.inputs).room.double().numpy()
                keep = b.room_mask.numpy()  # [R, A]
                parts["room"].append(
                    OutOfFold(
                        z, b.room_target.double().numpy(), keep, np.full(len(z), fold, np.int64)
                    )
                )
    width = net.config.num_outputs
    return {h: OutOfFold.concat(p, width) for h, p in parts.items()}


def apply_calibration(net: ContextNet, calibration: dict[str, HeadCalibration]) -> None:
    """Write the heads' maps into the network's calibration buffers."""
    with torch.no_grad():
        for head, c in calibration.items():
            getattr(net, f"{head}_scale").copy_(torch.tensor(c.scale))
            getattr(net, f"{head}_shift").copy_(torch.tensor(c.shift))


def train_calibrated(
    train_graphs: Sequence[EncodedGraph],
    val_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    config: ContextConfig,
    train_config: ContextTrainConfig,
    process: Process | None = None,
    progress: bool = False,
) -> CalibratedResult:
    """Fold models, calibration, final model. Raises TrainingError."""
    start = time.perf_counter()
    items = prepare(train_graphs, taxonomy, config, "train")
    val_items = prepare(val_graphs, taxonomy, config, "val")
    k = train_config.folds
    calibration: dict[str, HeadCalibration] = {}
    fold_runs: list[dict[str, Any]] = []
    if k:
        scenes = {g.scene_id for g in train_graphs}
        if len(scenes) < k:
            raise TrainingError(
                f"calibration with {k} folds needs at least {k} train scenes, got "
                f"{len(scenes)}; use fewer folds, or 0 for no calibration"
            )
        fold_of = scene_folds([g.scene_id for g in train_graphs], k, train_config.seed)
        fold = np.asarray([fold_of[g.scene_id] for g in train_graphs], dtype=np.int64)
        complete = set(complete_rows(train_graphs))
        oof: dict[str, list[OutOfFold]] = {h: [] for h in HEADS}
        for f in range(k):
            inside = [i for i in range(len(items)) if fold[i] != f]
            held = [i for i in range(len(items)) if fold[i] == f]
            res = train_context(
                [items[i] for i in inside],
                val_items,
                config,
                train_config,
                process,
                progress,
                desc=f"fold {f + 1}/{k}",
            )
            got = out_of_fold(res.model, items, [i for i in held if i in complete], held, f)
            for h in HEADS:
                oof[h].append(got[h])
            fold_runs.append(
                {
                    "fold": f,
                    "train_graphs": len(inside),
                    "held_out_scenes": sum(1 for v in fold_of.values() if v == f),
                    **res.val_metrics(),
                }
            )
        width = config.num_outputs
        calibration = {h: calibrate_head(OutOfFold.concat(oof[h], width)) for h in HEADS}
    final = train_context(items, val_items, config, train_config, process, progress)
    if calibration:
        apply_calibration(final.model, calibration)
    return CalibratedResult(final.model, final, calibration, fold_runs, time.perf_counter() - start)
