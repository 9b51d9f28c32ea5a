"""Model cards: generated from the checkpoint; the committed card of the shipped model is exactly
what the generator writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from model.evaluation.model_card import (
    HM3D_TERMS,
    NO_DATA_TERMS,
    ModelCardError,
    card_json,
    card_path,
    model_card,
    write_model_card,
)
from model.files import file_sha256
from model.paths import DEFAULT_CHECKPOINT, REPO_ROOT, V2_CHECKPOINT, last_checkpoint
from tests.model import tiny_scenes as fx

SHIPPED_REPORT = REPO_ROOT / "reports" / "report.json"


def test_the_committed_card_is_what_the_generator_writes() -> None:
    """Regenerate with `make model-card` (`ceci model-card model/weights/ceci_3.0.pt
    --report reports/report.json`) when this fails."""
    report = json.loads(SHIPPED_REPORT.read_text(encoding="utf-8"))
    expected = card_json(model_card(DEFAULT_CHECKPOINT, fx.taxonomy(), report))
    assert card_path(DEFAULT_CHECKPOINT).read_text(encoding="utf-8") == expected


def test_the_shipped_card_names_the_file_sha_and_the_hm3d_terms() -> None:
    card = json.loads(card_path(DEFAULT_CHECKPOINT).read_text(encoding="utf-8"))
    assert card["sha256"] == file_sha256(DEFAULT_CHECKPOINT)
    assert card["size_bytes"] == DEFAULT_CHECKPOINT.stat().st_size
    assert card["data_terms"] == HM3D_TERMS
    assert card["training"]["stopped"] == "early stop at epoch 98 (best 73, patience 25)"
    assert card["network"] == "context" and card["version"] == "3.0"
    config = card["model_config"]
    assert config["composite_room_types"] and config["class_type_term"] and config["evidence"]
    assert card["train_config"]["reveal_none"] == 0.5
    assert all(c["adopted"] for c in card["calibration"].values())
    assert len(card["training"]["folds"]) == 5
    assert card["evaluation"]["targets_met"] == {
        "beats_class_prior": True,
        "no_worse_than_room_context": True,
        "near_room_type_reference": True,
    }


def test_the_previous_shipped_model_keeps_its_card() -> None:
    """v1 (`ceci_1.pt`, the paper's GCN): its card names its own file and sha, the HM3D terms
    and the test results of its own report (kept in the card: reports/ now evaluates v2)."""
    v1 = DEFAULT_CHECKPOINT.with_name("ceci_1.pt")
    card = json.loads(card_path(v1).read_text(encoding="utf-8"))
    assert card["sha256"] == file_sha256(v1) and card["file"] == "ceci_1.pt"
    assert card["network"] == "gcn" and card["data_terms"] == HM3D_TERMS
    assert card["training"]["stopped"] == "early stop at epoch 27 (best 12, patience 15)"
    assert card["evaluation"]["wasserstein_indexed_category_mean"]["ceci"] < 0.52
    assert card == json.loads(card_json(model_card(v1, fx.taxonomy(), _v1_report(card))))


def test_the_last_v2_keeps_its_card() -> None:
    """2.2 (`ceci_2.2.pt`, the v2 network that reads no other object's outcome): its card names
    its own file and sha and the test results of its own report, and is what the generator
    writes."""
    v2 = V2_CHECKPOINT
    assert last_checkpoint(DEFAULT_CHECKPOINT) == v2 and last_checkpoint(v2) is None
    card = json.loads(card_path(v2).read_text(encoding="utf-8"))
    assert card["sha256"] == file_sha256(v2) and card["file"] == "ceci_2.2.pt"
    assert card["version"] == "2.2"
    assert card["network"] == "context" and card["data_terms"] == HM3D_TERMS
    config = card["model_config"]
    assert config["class_type_term"] and config["composite_room_types"] and not config["evidence"]
    assert "reveal_none" not in card["train_config"]  # it never applied
    assert card == json.loads(card_json(model_card(v2, fx.taxonomy(), _v1_report(card))))


def _v1_report(card: dict) -> dict:  # type: ignore[type-arg]
    """The parts of v1's evaluation report that its card summarizes (reports/ now holds v2's)."""
    ev = card["evaluation"]
    results = {
        k: {"nodes": ev["labelled_test_nodes"]} for k in ev["wasserstein_indexed_category_mean"]
    }
    for k, w in ev["wasserstein_indexed_category_mean"].items():
        results[k]["wasserstein_indexed_category_mean"] = w
    return {
        "checkpoint": {"sha256": card["sha256"]},
        "test_graphs": ev["test_graphs"],
        "results": results,
        "targets": {k: {"met": v} for k, v in ev["targets_met"].items()},
    }


def test_card_of_a_tiny_checkpoint(tmp_path: Path) -> None:
    ckpt = fx.train_tiny(tmp_path / "tiny.pt", epochs=2)
    written = write_model_card(ckpt, fx.taxonomy())
    assert written == tmp_path / "tiny.json"
    card = json.loads(written.read_text(encoding="utf-8"))
    assert (card["name"], card["version"], card["file"]) == ("tiny", "0", "tiny.pt")
    assert card["sha256"] == file_sha256(ckpt)
    assert card["model_config"]["hidden"] == 16 and card["train_config"]["epochs"] == 2
    assert card["training"]["epochs_run"] == 2 and card["training"]["stopped"].startswith("ran all")
    assert card["data"] == {"scenes": 32} and card["data_terms"] == NO_DATA_TERMS
    assert "evaluation" not in card


def test_a_report_of_another_checkpoint_is_refused(tmp_path: Path) -> None:
    ckpt = fx.train_tiny(tmp_path / "tiny.pt", epochs=1)
    report = json.loads(SHIPPED_REPORT.read_text(encoding="utf-8"))
    with pytest.raises(ModelCardError, match="not this one"):
        model_card(ckpt, fx.taxonomy(), report)
    with pytest.raises(ModelCardError, match="not an evaluation report"):
        model_card(ckpt, fx.taxonomy(), {"checkpoint": {}})
