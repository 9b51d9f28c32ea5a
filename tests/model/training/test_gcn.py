"""Training the GCN in the shared loop: masked MSE, determinism, early stopping, learning room
context on tiny data."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from model.nn.categories import category_mask
from model.nn.config import ModelConfig, TrainConfig
from model.training.gcn import masked_mse
from model.training.gcn import train_gcn as train
from model.training.loop import TrainingError
from tests.model import tiny_scenes as fx


def test_masked_mse_counts_only_labelled_category_entries() -> None:
    mask = category_mask([2, 2])
    probs = torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5], [0.0, 0.0, 0.0, 0.0]])
    target = torch.tensor([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.5], [9.0, 9.0, 9.0, 9.0]])
    has = torch.tensor([True, True, False])
    loss = masked_mse(probs, target, has, mask, torch.tensor([0, 1, 1]))
    # Node 0: two entries with squared error 1; node 1: two exact; node 2 ignored.
    assert float(loss) == pytest.approx(2.0 / 4.0)


def test_same_seed_gives_same_checkpoint_metrics_and_weights() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    tr, va = fx.graphs(12, 1, tax, mapping), fx.graphs(4, 2, tax, mapping)
    mc, tc = fx.tiny_configs(epochs=6)
    mc = dataclasses.replace(mc, dropout=0.2)  # dropout makes the RNG matter
    first = train(tr, va, tax, mc, tc)
    second = train(tr, va, tax, mc, tc)
    assert first.val_metrics() == second.val_metrics()
    assert "wall_s" not in first.val_metrics()  # it goes into the checkpoint: deterministic only
    for k, v in first.model.state_dict().items():
        assert torch.equal(v, second.model.state_dict()[k]), k


def test_training_learns_room_context() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    mc, tc = fx.tiny_configs(epochs=30)
    result = train(fx.graphs(32, 1, tax, mapping), fx.graphs(6, 2, tax, mapping), tax, mc, tc)
    # Chairs are dragged or carried by room, towels vs throws by room: a context-free model
    # cannot go below ~0.11 MSE here; the GCN must.
    assert result.history[0].val_loss > 0.05
    assert result.best_val_loss < 0.02


def test_early_stopping_stops_within_patience_of_best_epoch_and_says_so(
    capsys: pytest.CaptureFixture[str],
) -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    tc = TrainConfig(epochs=200, batch_size=8, patience=2, lr=0.05, threads=1)
    result = train(
        fx.graphs(8, 1, tax, mapping),
        fx.graphs(2, 2, tax, mapping),
        tax,
        ModelConfig(hidden=8),
        tc,
        progress=True,
    )
    assert result.epochs_run < result.max_epochs == 200
    assert result.epochs_run == result.best_epoch + tc.patience
    assert result.best_val_loss == min(r.val_loss for r in result.history)
    summary = f"early stop at epoch {result.epochs_run} (best {result.best_epoch}, patience 2)"
    assert result.stop_summary() == summary
    # The progress bar (stderr) shows the last epoch run of the 200 allowed, then that line.
    err = capsys.readouterr().err
    *bar, last = err.rstrip().splitlines()
    assert last == f"train: {summary}"
    final = bar[-1].split("\r")[-1]
    assert final.startswith(f"train: {100 * result.epochs_run / 200:3.0f}%")  # as tqdm rounds
    assert f"| {result.epochs_run}/200 [" in final


def test_a_run_to_the_epoch_limit_says_so() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    mc, tc = fx.tiny_configs(epochs=2)
    result = train(fx.graphs(4, 1, tax, mapping), fx.graphs(2, 2, tax, mapping), tax, mc, tc)
    assert result.epochs_run == result.max_epochs == 2
    assert result.stop_summary() == f"ran all 2 epochs (best {result.best_epoch})"


def test_graphs_without_targets_are_rejected_naming_the_split() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    bad = fx.graphs(2, 1, tax, mapping)
    bad[0].target = None
    mc, tc = fx.tiny_configs(epochs=1)
    with pytest.raises(TrainingError, match="train graph 's1_0' has no targets"):
        train(bad, fx.graphs(1, 2, tax, mapping), tax, mc, tc)


def test_config_mismatching_the_taxonomy_is_rejected() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    gs = fx.graphs(2, 1, tax, mapping)
    with pytest.raises(TrainingError, match="num_outputs"):
        train(gs, gs, tax, ModelConfig(num_outputs=9), TrainConfig(epochs=1))
