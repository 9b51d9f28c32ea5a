"""The whole evaluation: report files, the proper scores of every estimator, `ceci evaluate`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from model.evaluation.evaluate import evaluate_all
from model.evaluation.report import report_markdown, write_report
from model.files import file_sha256
from model.nn.predictor import Predictor
from tests.model import tiny_scenes as fx
from tests.model.training.tiny_cache import write_tiny_cache


def test_report_files_and_targets(tmp_path: Path) -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    predictor = Predictor.from_checkpoint(
        fx.train_tiny(tmp_path / "t.pt", epochs=20), taxonomy=tax, mapping=mapping
    )
    report = evaluate_all(
        predictor, fx.graphs(20, 1, tax, mapping), fx.graphs(6, 3, tax, mapping), tax
    )
    paths = write_report(report, tax, tmp_path / "rep")
    names = {p.name for p in paths}
    assert {"report.json", "report.md", "fig2_ceci_chair.png", "fig2_ceci_fabric.png"} <= names
    assert {"reliability_objects.png", "reliability_rooms.png"} <= names
    doc = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert set(doc["results"]) == {"ceci", "previous", "class_prior", "room_context", "room_type"}
    assert doc["targets"]["beats_class_prior"]["met"] is True
    proper = doc["proper_scores"]
    assert set(proper["objects"]["scores"]) == set(doc["object_names"])
    assert set(proper["rooms"]) == {"0", "0.2", "0.5"}
    assert set(proper["rooms"]["0.2"]["all"]["scores"]) == set(doc["room_names"])
    assert proper["bootstrap"] == {"draws": 1000, "seed": 0, "scenes": 6, "level": 0.95}
    # the previous model is the same checkpoint here: every difference is 0 (float noise)
    same = proper["objects"]["differences"]["previous"]["mean"]["brier"]
    assert same == pytest.approx({"difference": 0.0, "low": 0.0, "high": 0.0}, abs=1e-5)
    # the trained model beats the class prior on context data, with an interval below 0
    vs_prior = proper["objects"]["differences"]["class_prior"]["mean"]["brier"]
    assert vs_prior["high"] < 0 and vs_prior["low"] <= vs_prior["difference"] <= vs_prior["high"]
    assert set(doc["goals"]) == {
        "object_brier",
        "object_vs_room_type",
        "room_brier",
        "room_vs_constant",
        "hidden_at_0.3",
        "hidden_at_0.5",
        "calibration",  # "no_worse_at_0" needs a last shipped model
    }
    revealed = doc["revealed"]
    assert list(revealed["levels"]) == ["0", "0.1", "0.3", "0.5"]
    assert set(revealed["levels"]["0.3"]["scores"]) == set(doc["revealed_names"]) - {"last"}
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.index("## Headline: proper scores") < md.index("## Comparison with the paper")
    assert "(a) support = affordance index" in md and "(b) probability vectors" in md
    assert "0.1517" in md and "0.2062" in md  # the paper's figures sit next to ours
    assert "### Why Tables I and II cannot be the headline" in md
    assert "![object reliability](reliability_objects.png)" in md
    assert "## Hidden objects, with some objects' truth known" in md and "### 30% revealed" in md


def _without_sweep_sections(md: str) -> str:
    """report.md with the sections that only a sweep record adds left out."""
    sections = md.split("\n## ")
    kept = [s for s in sections if not s.startswith(("Hidden/dropout sweep", "Sweep details"))]
    return "\n## ".join(kept)


def test_cli_train_then_evaluate_twice_regenerates_the_whole_report(tmp_path: Path) -> None:
    """`ceci train`, then `ceci evaluate` with its flags; a second `ceci evaluate --out DIR`
    regenerates the whole report (the same numbers and text), now with the sweep table of
    DIR/sweep.json, and leaves sweep.json alone."""
    from model.data.dataset_cache import load_dataset
    from service.cli.main import main

    cache = write_tiny_cache(tmp_path / "ds.npz", train=8)
    ckpt = tmp_path / "c.pt"
    args = ["--dataset", str(cache), "--quiet"]
    assert main(["train", *args, "--out", str(ckpt), "--epochs", "3", "--hidden", "8"]) == 0
    out = tmp_path / "reports"
    previous = fx.train_tiny(tmp_path / "prev.pt", epochs=2)
    argv = ["evaluate", *args, "--model-path", str(ckpt), "--previous-model-path", str(previous)]
    argv += ["--bootstrap", "200", "--seed", "3", "--out", str(out)]
    assert main(argv) == 0
    doc = json.loads((out / "report.json").read_text())
    assert doc["proper_scores"]["bootstrap"]["draws"] == 200
    assert doc["proper_scores"]["bootstrap"]["seed"] == 3
    assert doc["previous_checkpoint"]["sha256"] == file_sha256(previous)
    assert doc["checkpoint"]["sha256"] == file_sha256(ckpt)
    assert doc["training"]["val_metrics"]["epochs_run"] == 3
    best = doc["training"]["val_metrics"]["best_epoch"]
    assert doc["training"]["stopped"] == f"ran all 3 epochs (best {best})"
    assert doc["results"]["ceci"]["nodes"] == fx.labelled_count(load_dataset(cache).test)
    assert "sweep" not in doc
    first = (out / "report.md").read_text()
    assert "## Training" in first and "## Sweep details" not in first

    sweep = {
        "stage_1": {
            "runs": [
                {"hidden": 8, "dropout": 0.0, "val_loss": 0.25, "best_epoch": 2, "epochs_run": 3}
            ]
        },
        "chosen": {"hidden": 8, "dropout": 0.0},
    }
    sweep_text = json.dumps(sweep, indent=2) + "\n"
    (out / "sweep.json").write_text(sweep_text)
    assert main(argv) == 0
    assert json.loads((out / "report.json").read_text()) == {**doc, "sweep": sweep}
    second = (out / "report.md").read_text()
    assert "| stage_1 | 8 | 0.0 | 0.25000 | 2 | 3 |" in second
    assert "## Sweep details" in second and "## Training" in second
    assert _without_sweep_sections(second) == first
    assert (out / "sweep.json").read_text() == sweep_text


def test_the_last_shipped_model_is_scored_beside_the_previous_one(tmp_path: Path) -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    predictor = Predictor.from_checkpoint(
        fx.train_tiny(tmp_path / "t.pt", epochs=5), taxonomy=tax, mapping=mapping
    )
    report = evaluate_all(
        predictor,
        fx.graphs(8, 1, tax, mapping),
        fx.graphs(4, 2, tax, mapping),
        tax,
        last=predictor,
        draws=50,
    )
    for names in (report["object_names"], report["room_names"]):
        keys = list(names)
        assert keys.index("last") + 1 == keys.index("previous")
        assert names["last"] == f"last shipped model (version {predictor.info.version})"
    proper = report["proper_scores"]
    assert set(proper["objects"]["scores"]) == set(report["object_names"])
    same = proper["objects"]["differences"]["last"]["mean"]["brier"]
    assert same == pytest.approx({"difference": 0.0, "low": 0.0, "high": 0.0}, abs=1e-5)
    assert report["last_checkpoint"]["sha256"] == predictor.info.sha256
    md = report_markdown(report, tax)
    assert "last shipped model: `" in md and "| last shipped model (version" in md
