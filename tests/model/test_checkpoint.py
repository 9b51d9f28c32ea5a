"""Checkpoints: round trip, and typed errors for missing, corrupt and mismatched files."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from model.checkpoint import REQUIRED_KEYS, CheckpointError, load_checkpoint, save_checkpoint
from model.config import ModelConfig, TrainConfig
from model.network import CECINet, category_mask, graph_data, predict
from model.taxonomy import load_taxonomy, parse_taxonomy
from tests.model import ceci_fixtures as fx


def _saved(tmp_path: Path) -> tuple[Path, CECINet]:
    torch.manual_seed(0)
    net = CECINet(ModelConfig(hidden=8)).eval()
    path = save_checkpoint(
        tmp_path / "c.pt",
        net,
        load_taxonomy(),
        TrainConfig(epochs=3),
        {"graphs": {"train": 2}},
        {"val_loss": 0.5},
        name="unit",
        version="7",
    )
    return path, net


def test_round_trip_restores_config_metadata_and_outputs(tmp_path: Path) -> None:
    path, net = _saved(tmp_path)
    tax = load_taxonomy()
    ckpt = load_checkpoint(path, tax)
    assert ckpt.config == net.config
    assert ckpt.train_config == TrainConfig(epochs=3)
    assert (ckpt.name, ckpt.version) == ("unit", "7")
    assert ckpt.labels == list(tax.input_labels)
    assert ckpt.taxonomy_sha256 == tax.sha256
    assert ckpt.data_summary == {"graphs": {"train": 2}}
    assert ckpt.val_metrics == {"val_loss": 0.5}
    data = graph_data(fx.encode(fx.scene(["office"], 0), tax, fx.raw_mapping(tax), "s"))
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    assert torch.equal(predict(net, data, mask), predict(ckpt.model, data, mask))


def test_payload_holds_every_documented_key(tmp_path: Path) -> None:
    path, _ = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    assert set(REQUIRED_KEYS) <= set(raw)


def test_missing_file_raises(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        load_checkpoint(tmp_path / "nope.pt", load_taxonomy())


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", b"PK\x03\x04garbage"])
def test_corrupt_file_raises(tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(content)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(bad, load_taxonomy())


class _Evil:
    pass


def test_pickled_objects_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"format_version": 1, "model": _Evil()}, path)
    with pytest.raises(CheckpointError, match="corrupt"):
        load_checkpoint(path, load_taxonomy())


def test_taxonomy_mismatch_raises_naming_both_hashes(tmp_path: Path) -> None:
    path, _ = _saved(tmp_path)
    tax = load_taxonomy()
    other = parse_taxonomy(
        {
            "classes": [*tax.classes[:-1], "vase"],
            "structural_labels": list(tax.structural_labels),
            "categories": {
                n: {"classes": list(c.classes), "affordances": list(c.affordances)}
                for n, c in tax.categories.items()
            },
        }
    )
    with pytest.raises(CheckpointError, match=f"{other.sha256[:12]}.*ceci train"):
        load_checkpoint(path, other)


@pytest.mark.parametrize("key", ["taxonomy_sha256", "config", "model"])
def test_missing_key_raises(tmp_path: Path, key: str) -> None:
    path, _ = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    del raw[key]
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match=f"missing key.*{key}"):
        load_checkpoint(path, load_taxonomy())


def test_weights_not_matching_config_raise(tmp_path: Path) -> None:
    path, net = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    raw["config"] = dataclasses.asdict(dataclasses.replace(net.config, hidden=16))
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match="weights do not fit"):
        load_checkpoint(path, load_taxonomy())
