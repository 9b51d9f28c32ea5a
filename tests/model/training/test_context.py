"""Training the v2 network in the shared loop: the loss goes down, runs are deterministic, fold
calibration, and `torchrun` with 2 processes gives the single-process weights within float
rounding."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from model.nn.checkpoint import load_checkpoint_state
from model.paths import REPO_ROOT
from model.training.calibrated_run import complete_rows
from model.training.calibrated_run import train_calibrated as fit
from model.training.context import batch_counts, make_batch, prepare
from model.training.loop import TrainingError
from service.cli.main import main
from tests.model import tiny_scenes as fx
from tests.model.training.tiny_cache import write_tiny_cache


@pytest.fixture(scope="module")
def data() -> tuple[list, list]:  # type: ignore[type-arg]
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    return fx.graphs(12, 1, tax, mapping), fx.graphs(4, 2, tax, mapping)


def test_training_lowers_the_loss_and_is_deterministic(data: tuple[list, list]) -> None:  # type: ignore[type-arg]
    train, val = data
    cfg, tc = fx.tiny_context_configs(epochs=15, dropout=0.2)
    a = fit(train, val, fx.taxonomy(), cfg, tc)
    b = fit(train, val, fx.taxonomy(), cfg, tc)
    hist = a.final.history
    assert hist[-1].train_loss < hist[0].train_loss and a.final.best_val_loss < hist[0].val_loss
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)


def test_fold_calibration_records_its_evidence(data: tuple[list, list]) -> None:  # type: ignore[type-arg]
    train, val = data
    cfg, tc = fx.tiny_context_configs(epochs=5, folds=3)
    res = fit(train, val, fx.taxonomy(), cfg, tc)
    assert [f["fold"] for f in res.folds] == [0, 1, 2]
    assert sum(f["held_out_scenes"] for f in res.folds) == 12
    cal = res.calibration_dict()
    assert set(cal) == {"success", "room"}
    for head, c in cal.items():
        buf_scale = getattr(res.model, f"{head}_scale").tolist()
        assert buf_scale == pytest.approx(c["scale"])
        assert c["out_of_fold_raw"]["entries"] > 0
    with pytest.raises(TrainingError, match="needs at least 13 train scenes"):
        fit(train, val, fx.taxonomy(), cfg, fx.tiny_context_configs(folds=13)[1])


def test_batches_and_counts(data: tuple[list, list]) -> None:  # type: ignore[type-arg]
    train, _ = data
    cfg, _ = fx.tiny_context_configs()
    items = prepare(train, fx.taxonomy(), cfg, "train")
    counts = batch_counts(items, [0, 1, 2])
    assert counts == tuple(sum(c) for c in zip(*(items[i].counts for i in (0, 1, 2)), strict=True))
    b = make_batch(items, [0, 2], 16, epoch=1, seed=0, dropout=0.5, room_type_dropout=1.0)
    assert b.masks is not None and set(b.masks) >= {"room1", "object2"}
    assert (b.inputs.room_type == -1).all()
    again = make_batch(items, [2], 16, epoch=1, seed=0, dropout=0.5)
    rooms0 = len(items[0].inputs.room_rows)
    assert b.masks is not None and again.masks is not None
    assert torch.equal(b.masks["room1"][rooms0:], again.masks["room1"])  # per graph, not per batch
    assert complete_rows(train) == list(range(12))


def _state(path: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint_state(path, fx.taxonomy()).state


def test_torchrun_two_processes_equals_one(tmp_path: Path) -> None:
    """Unequal shares (batch 5 over 2 ranks; the final model's last batch of 1 leaves rank 1 an
    empty share), dropout and room-type dropout, 2 folds."""
    cache = write_tiny_cache(tmp_path / "ds.npz", train=6)
    args = ["train", "--dataset", str(cache), "--epochs", "3", "--batch-size", "5", "--folds", "2"]
    args += ["--hidden", "16", "--dropout", "0.3", "--lr", "0.01", "--quiet"]
    assert main([*args, "--out", str(tmp_path / "one.pt")]) == 0
    env = {k: v for k, v in os.environ.items() if k not in ("RANK", "WORLD_SIZE", "LOCAL_RANK")}
    run = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2"]
    run += ["-m", "service.cli.main", *args, "--out", str(tmp_path / "two.pt")]
    done = subprocess.run(run, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    one, two = _state(tmp_path / "one.pt"), _state(tmp_path / "two.pt")
    assert set(one) == set(two)
    diff = max(float((one[k] - two[k]).abs().max()) for k in one)
    assert diff <= 1e-6  # float64 training: rounding level (float32 storage)
    a = json.loads((tmp_path / "one.json").read_text())["training"]
    b = json.loads((tmp_path / "two.json").read_text())["training"]
    assert (a["best_epoch"], a["epochs_run"]) == (b["best_epoch"], b["epochs_run"])
    assert np.isclose(a["val_loss"], b["val_loss"], rtol=1e-4)


def test_training_reveals_labelled_objects_per_graph_and_epoch(data: tuple[list, list]) -> None:  # type: ignore[type-arg]
    from dataclasses import replace

    from model.training.context import Reveal, evaluate_loss, reveals

    train, val = data
    cfg, _ = fx.tiny_context_configs()
    cfg = replace(cfg, evidence=True)
    items = prepare(train, fx.taxonomy(), cfg, "train")
    reveal = Reveal(cfg.category_sizes, none=0.0)
    b = make_batch(items, list(range(len(items))), 16, epoch=3, seed=0, reveal=reveal)
    known = b.inputs.obj_known
    assert known is not None and b.inputs.obj_afforded is not None
    labelled = np.concatenate([i.labelled for i in items])
    assert known.any() and not known[~labelled].any()  # only labelled objects are revealed
    assert np.array_equal(known, b.success_mask.numpy() & known)  # within their own slice
    truth = b.success_target.numpy() > 0
    assert np.array_equal(b.inputs.obj_afforded, truth & known)
    again = make_batch(items, list(range(len(items))), 16, epoch=3, seed=0, reveal=reveal)
    assert np.array_equal(again.inputs.obj_known, known)  # seeded by (seed, epoch, graph)
    other = make_batch(items, list(range(len(items))), 16, epoch=4, seed=0, reveal=reveal)
    assert not np.array_equal(other.inputs.obj_known, known)
    never = make_batch(
        items, [0, 1], 16, epoch=3, seed=0, reveal=Reveal(cfg.category_sizes, none=1.0)
    )
    assert never.inputs.obj_known is not None and not never.inputs.obj_known.any()
    # validation reveals fixed shares; a network without evidence is validated without
    assert [r.fraction for r in reveals(cfg) if r is not None] == [0.0, 0.3]
    assert reveals(replace(cfg, evidence=False)) == [None]
    from model.nn.context import ContextNet

    net = ContextNet(cfg).double()
    from model.nn.categories import category_mask

    loss = evaluate_loss(
        net, prepare(val, fx.taxonomy(), cfg, "val"), category_mask(cfg.category_sizes), 1.0
    )
    assert np.isfinite(loss)
