"""Checkpoints: round trip, the taxonomy they carry, and typed errors for missing, corrupt and
mismatched files (both loaders: `load_checkpoint` and the network-free `load_checkpoint_state`)."""

from __future__ import annotations

import contextlib
import dataclasses
import random
import warnings
import zipfile
from pathlib import Path
from typing import Any

import pytest
import torch

from model.nn.checkpoint import (
    REQUIRED_KEYS,
    CheckpointError,
    TaxonomyMismatchError,
    file_sha256,
    load_checkpoint,
    load_checkpoint_state,
    save_checkpoint,
)
from model.nn.config import ContextConfig, ContextTrainConfig, ModelConfig, TrainConfig
from model.nn.context import ContextNet
from model.nn.gcn import CECINet, normalized_adjacency
from model.nn.trained_taxonomy import taxonomy_record
from model.taxonomy.room_types import load_room_types, parse_room_types
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy, parse_taxonomy
from tests.model import tiny_scenes as fx

LOADERS = [load_checkpoint, load_checkpoint_state]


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
    assert ckpt.taxonomy is tax and ckpt.notes == []
    enc = fx.encode(fx.scene(["office"], 0), tax, fx.raw_mapping(tax), "s")
    labels = torch.as_tensor(enc.labels)
    adj = normalized_adjacency(enc.edge_index, enc.num_nodes)
    with torch.no_grad():
        assert torch.equal(net(labels, adj), ckpt.model(labels, adj))


def test_payload_holds_every_documented_key_and_its_taxonomy(tmp_path: Path) -> None:
    path, _ = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    assert set(REQUIRED_KEYS) == set(raw)
    tax = load_taxonomy()
    assert raw["taxonomy"] == taxonomy_record(tax)
    assert list(raw["taxonomy"]["categories"]["chair"]["affordances"]) == list(
        tax.categories["chair"].affordances
    )


@pytest.mark.parametrize("loader", LOADERS)
def test_missing_file_raises(tmp_path: Path, loader: Any) -> None:
    with pytest.raises(CheckpointError, match="not found"):
        loader(tmp_path / "nope.pt", load_taxonomy())


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", b"PK\x03\x04garbage"])
def test_corrupt_file_raises(tmp_path: Path, content: bytes, loader: Any) -> None:
    bad = tmp_path / "bad.pt"
    bad.write_bytes(content)
    with pytest.raises(CheckpointError, match="corrupt"):
        loader(bad, load_taxonomy())


def _load_quietly(path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # torch warns about unusual pickle protocols
        load_checkpoint_state(path, load_taxonomy())


@pytest.mark.parametrize("legacy", [False, True], ids=["zip", "legacy"])
def test_damaged_bytes_raise_only_checkpoint_error(tmp_path: Path, legacy: bool) -> None:
    """Every truncation fails as CheckpointError; bit flips load or fail as CheckpointError,
    whatever torch's unpickler raised (IndexError, KeyError, struct.error, ...)."""
    path, _ = _saved(tmp_path)
    torch.save(torch.load(path, weights_only=True), path, _use_new_zipfile_serialization=not legacy)
    good = path.read_bytes()
    bad = tmp_path / "damaged.pt"
    for cut in range(0, len(good), max(1, len(good) // 60)):
        bad.write_bytes(good[:cut])
        with pytest.raises(CheckpointError, match="corrupt"):
            _load_quietly(bad)
    rng = random.Random(0)
    for _ in range(150):
        flipped = bytearray(good)
        for _ in range(rng.randrange(1, 4)):
            flipped[rng.randrange(len(flipped))] = rng.randrange(256)
        bad.write_bytes(bytes(flipped))
        with contextlib.suppress(CheckpointError):  # any other exception fails the test
            _load_quietly(bad)


def test_state_loader_returns_weights_config_and_metadata(tmp_path: Path) -> None:
    path, net = _saved(tmp_path)
    tax = load_taxonomy()
    st = load_checkpoint_state(path, tax)
    assert st.config == net.config and st.train_config == TrainConfig(epochs=3)
    assert (st.name, st.version, st.taxonomy_sha256) == ("unit", "7", tax.sha256)
    assert st.labels == list(tax.input_labels)
    assert st.data_summary == {"graphs": {"train": 2}} and st.val_metrics == {"val_loss": 0.5}
    ref = net.state_dict()
    assert set(st.state) == set(ref)
    assert all(torch.equal(st.state[k], v) for k, v in ref.items())


@pytest.mark.parametrize(
    ("key", "value", "needle"),
    [
        ("model", [1, 2], "weights do not fit.*must map parameter names to tensors"),
        ("model", {"convs.0.bias": "x"}, "weights do not fit"),
        ("data_summary", [1], "data_summary: expected a dict"),
        ("taxonomy", 3, "taxonomy:"),
        ("taxonomy", {"classes": ["a"], "structural_labels": [1]}, "taxonomy:"),
        ("config", {"hidden": 8, "width": 2}, r"unknown field\(s\) \['width'\]"),
    ],
)
def test_state_loader_rejects_malformed_fields(
    tmp_path: Path, key: str, value: Any, needle: str
) -> None:
    path, _ = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    raw[key] = value
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match=needle):
        load_checkpoint_state(path, load_taxonomy())


class _Evil:
    pass


@pytest.mark.parametrize("loader", LOADERS)
def test_pickled_objects_are_refused(tmp_path: Path, loader: Any) -> None:
    path = tmp_path / "evil.pt"
    torch.save({"format_version": 1, "model": _Evil()}, path)
    with pytest.raises(CheckpointError, match="corrupt"):
        loader(path, load_taxonomy())


def _edited(tax: Taxonomy, **categories: dict[str, Any]) -> Taxonomy:
    """`tax` with categories replaced or added (name → {"classes", "affordances"})."""
    record = taxonomy_record(tax)
    for name, cat in tax.categories.items():
        phrases = {a: list(p) for a, p in cat.phrases.items()}
        record["categories"][name] |= {"question": cat.question, "phrases": phrases}
    record["categories"] |= categories
    record["classes"] += [
        c for cat in categories.values() for c in cat["classes"] if c not in record["classes"]
    ]
    return parse_taxonomy(record, source="edited.toml")


@pytest.mark.parametrize("loader", LOADERS)
def test_a_contradicting_taxonomy_raises_once_naming_every_difference(
    tmp_path: Path, loader: Any
) -> None:
    path, _ = _saved(tmp_path)
    tax = load_taxonomy()
    chair = {"classes": ["chair"], "affordances": ["dragged", "carried", "sat_on"]}
    other = parse_taxonomy(
        {**taxonomy_record(_edited(tax, chair=chair)), "classes": [*tax.classes[:-1], "vase"]},
        source="edited.toml",
    )
    with pytest.raises(TaxonomyMismatchError) as info:
        loader(path, other)
    msg = str(info.value)
    assert "edited.toml contradict" in msg and "['toy'] are missing" in msg
    assert "category 'chair' has affordances ['dragged', 'carried', 'sat_on']" in msg
    assert "retrain with `ceci train`" in msg


def test_a_taxonomy_that_only_adds_is_served_as_trained_with_notes(tmp_path: Path) -> None:
    path, _ = _saved(tmp_path)
    tax = load_taxonomy()
    lamp = {"classes": ["lamp", "lantern"], "affordances": ["on", "off"]}
    ckpt = load_checkpoint(path, _edited(tax, lighting=lamp))
    assert list(ckpt.taxonomy.categories) == list(tax.categories)
    assert ckpt.taxonomy.input_labels == tax.input_labels and ckpt.taxonomy_sha256 == tax.sha256
    assert ckpt.taxonomy.categories["chair"].phrases == tax.categories["chair"].phrases
    assert ckpt.notes == [
        "taxonomy category 'lighting' (classes lamp, lantern) is unknown to model unit 7: "
        "objects of those classes get no estimate until a model is retrained with it",
        "taxonomy class(es) lantern are unknown to model unit 7: objects of them are read as "
        "unknown",
    ]


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("key", ["taxonomy", "config", "model"])
def test_missing_key_raises(tmp_path: Path, key: str, loader: Any) -> None:
    path, _ = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    del raw[key]
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match=f"missing key.*{key}"):
        loader(path, load_taxonomy())


def test_weights_not_matching_config_raise(tmp_path: Path) -> None:
    path, net = _saved(tmp_path)
    raw = torch.load(path, weights_only=True)
    raw["config"] = dataclasses.asdict(dataclasses.replace(net.config, hidden=16))
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match="weights do not fit"):
        load_checkpoint(path, load_taxonomy())


def test_the_bytes_depend_only_on_the_content(tmp_path: Path) -> None:
    """Same weights and metadata → same file, whatever its name (torch would write the name into
    the zip) and however often it is rewritten: the sha256 in /readyz is the weights' identity."""
    torch.manual_seed(0)
    net = CECINet(ModelConfig(hidden=8)).eval()
    tax = load_taxonomy()

    def save(path: Path) -> Path:
        return save_checkpoint(path, net, tax, TrainConfig(epochs=3), {"graphs": 2}, {"v": 0.5})

    paths = [save(tmp_path / "a.pt"), save(tmp_path / "sub" / "other_name.pt")]
    paths.append(save(tmp_path / "a.pt"))  # replaced in place
    assert len({p.read_bytes() for p in paths}) == 1
    assert len({file_sha256(p) for p in paths}) == 1
    assert zipfile.ZipFile(paths[0]).namelist()[0] == "archive/data.pkl"
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["a.pt", "other_name.pt"]
    other = CECINet(ModelConfig(hidden=8)).eval()  # new random weights → another sha
    assert file_sha256(save_checkpoint(tmp_path / "b.pt", other, tax)) != file_sha256(paths[0])


# ------------------------------------------------------------------ v2 (context) checkpoints


def _saved_context(tmp_path: Path) -> tuple[Path, ContextNet]:
    torch.manual_seed(0)
    net = ContextNet(ContextConfig(hidden=8)).eval()
    with torch.no_grad():
        net.success_scale.fill_(0.7)
    path = save_checkpoint(
        tmp_path / "v2.pt",
        net,
        load_taxonomy(),
        ContextTrainConfig(epochs=3),
        {"graphs": {"train": 2}},
        {"val_loss": 0.5},
        name="unit",
        version="2",
        room_types=load_room_types(),
        calibration={"success": {"adopted": True}},
    )
    return path, net


def test_context_round_trip_keeps_room_types_calibration_and_buffers(tmp_path: Path) -> None:
    path, net = _saved_context(tmp_path)
    ckpt = load_checkpoint(path, load_taxonomy(), load_room_types())
    assert ckpt.architecture == "context" and ckpt.is_context
    assert ckpt.config == net.config and ckpt.train_config == ContextTrainConfig(epochs=3)
    assert ckpt.room_types == list(load_room_types().names)
    assert ckpt.calibration == {"success": {"adopted": True}}
    assert isinstance(ckpt.model, ContextNet)
    assert torch.equal(ckpt.model.success_scale, torch.full((12,), 0.7))
    raw = torch.load(path, weights_only=True)
    assert raw["format_version"] == 3 and raw["architecture"] == "context"
    assert raw["room_types"] == list(load_room_types().names)


def test_context_checkpoint_for_other_room_types_is_refused(tmp_path: Path) -> None:
    path, _ = _saved_context(tmp_path)
    other = parse_room_types({"types": {f"t{i}": {} for i in range(10)}}, source="other.toml")
    with pytest.raises(TaxonomyMismatchError, match=r"other.toml contradict.*room type.*retrain"):
        load_checkpoint_state(path, load_taxonomy(), other)


def test_added_room_types_leave_the_trained_ones_with_a_note(tmp_path: Path) -> None:
    path, _ = _saved_context(tmp_path)
    today = load_room_types()
    types = {n: {"synonyms": list(today.synonyms[n])} for n in today.names}
    more = parse_room_types({"types": {**types, "attic": {"synonyms": ["loft"]}}})
    ckpt = load_checkpoint_state(path, load_taxonomy(), more)
    assert ckpt.room_vocabulary is not None
    assert ckpt.room_vocabulary.names == today.names and ckpt.room_types == list(today.names)
    assert ckpt.room_vocabulary.index("master bedroom") == 0  # synonyms read from today's file
    assert ckpt.room_vocabulary.index("loft") == -1
    assert ckpt.notes == [
        "room type(s) attic are unknown to model unit 2: rooms of them are read as of no known type"
    ]


def test_saving_a_context_network_needs_room_types(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="needs its room_types"):
        save_checkpoint(tmp_path / "x.pt", ContextNet(ContextConfig(hidden=4)), load_taxonomy())


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda raw: raw.update(architecture="transformer"), "architecture 'transformer'"),
        (lambda raw: raw.pop("room_types"), r"missing key\(s\) \['room_types'\]"),
        (lambda raw: raw.update(room_types=["a"]), "lists 1 room types"),
        (
            lambda raw: raw.update(format_version=4),
            r"format_version 4; this code reads \[3\]",
        ),
        (lambda raw: raw["config"].update(category_sizes=[6, 6]), "categories of"),
    ],
)
def test_malformed_context_checkpoints_are_refused(
    tmp_path: Path, change: Any, needle: str
) -> None:
    path, _ = _saved_context(tmp_path)
    raw = torch.load(path, weights_only=True)
    change(raw)
    torch.save(raw, path)
    with pytest.raises(CheckpointError, match=needle):
        load_checkpoint_state(path, load_taxonomy())
