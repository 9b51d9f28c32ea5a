"""Evaluation: both distance readings, moments, correlations, baselines and the report files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from model.nn.checkpoint import file_sha256
from model.nn.predictor import Predictor
from model.training.baselines import ClassPrior, RoomContext, RoomTypeReference, room_class_counts
from model.training.evaluate import (
    ArgmaxOneHot,
    ConstantFirst,
    PredictorEstimator,
    collect,
    distances,
    evaluate_all,
    evaluate_estimator,
    moments,
    pearson_matrix,
    write_report,
)
from tests.model import tiny_scenes as fx
from tests.model.training.tiny_cache import write_tiny_cache


@pytest.mark.parametrize(
    ("pred", "truth", "w_indexed", "w_samples"),
    [
        ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 2.0, 0.0),  # mass moved 2 slots; same multiset
        ([0.5, 0.5, 0.0], [0.5, 0.5, 0.0], 0.0, 0.0),
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], 1.0, 0.0),
        ([1.0, 0.0, 0.0], [0.5, 0.5, 0.0], 0.5, 1.0 / 3.0),
    ],
)
def test_the_two_readings_of_wasserstein(
    pred: list[float], truth: list[float], w_indexed: float, w_samples: float
) -> None:
    d = distances(np.array([pred]), np.array([truth]))
    assert d["indexed"]["wasserstein"][0] == pytest.approx(w_indexed)
    assert d["samples"]["wasserstein"][0] == pytest.approx(w_samples)
    assert d["indexed"]["energy"][0] >= 0 and d["samples"]["energy"][0] >= 0


def test_moments_match_scipy() -> None:
    v = np.random.default_rng(0).gamma(2.0, size=50)
    m = moments(v)
    assert m["mean"] == pytest.approx(v.mean())
    assert m["variance"] == pytest.approx(v.var(ddof=1))
    assert m["skewness"] == pytest.approx(stats.skew(v))
    assert m["kurtosis"] == pytest.approx(stats.kurtosis(v))


def test_pearson_matrix_matches_corrcoef_and_marks_constants() -> None:
    rng = np.random.default_rng(1)
    a, b = rng.random((20, 3)), rng.random((20, 4))
    b[:, 2] = 1.0
    r = pearson_matrix(a, b)
    assert r.shape == (3, 4)
    assert r[1, 3] == pytest.approx(np.corrcoef(a[:, 1], b[:, 3])[0, 1])
    assert np.isnan(r[:, 2]).all()


def test_room_class_counts_count_room_mates() -> None:
    tax = fx.taxonomy()
    enc = fx.encode(fx.scene(["office"], 0), tax, fx.raw_mapping(tax), "s")
    counts = room_class_counts(enc, len(tax.classes))
    chair_rows = np.flatnonzero(enc.category == 0)
    desk = tax.classes.index("desk")
    assert counts[chair_rows, desk].tolist() == [1.0] * len(chair_rows)
    assert counts[0].sum() == 0  # the building row lies in no room


def test_class_prior_is_the_training_mean_per_class() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    train = fx.graphs(10, 1, tax, mapping)
    prior = ClassPrior.fit(train, tax)
    chair = tax.classes.index("chair")
    rows = []
    for g in train:
        assert g.target is not None and g.has_target is not None
        rows += [g.target[i] for i in np.flatnonzero(g.has_target & (g.labels == chair))]
    assert np.allclose(prior.means[chair], np.mean(rows, axis=0))


def test_context_baselines_beat_the_class_prior_on_context_data() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    train, test = fx.graphs(20, 1, tax, mapping), fx.graphs(6, 3, tax, mapping)
    w = {
        name: evaluate_estimator(est.fit(train, tax), test, tax)[
            "wasserstein_indexed_category_mean"
        ]
        for name, est in (("prior", ClassPrior), ("room", RoomContext), ("type", RoomTypeReference))
    }
    assert w["room"] < 0.5 * w["prior"]
    assert w["type"] < 0.5 * w["prior"]


def test_collect_keeps_only_labelled_nodes() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    test = fx.graphs(3, 3, tax, mapping)
    nodes = collect(ClassPrior.fit(test, tax), test, tax)
    assert nodes.pred.shape == (fx.labelled_count(test), 3)
    assert np.allclose(nodes.truth.sum(1), 1.0)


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
        "object_ece",
        "object_vs_room_type",
        "room_brier",
        "room_vs_constant",
    }
    md = (tmp_path / "rep" / "report.md").read_text()
    assert md.index("## Headline: proper scores") < md.index("## Comparison with the paper")
    assert "(a) support = affordance index" in md and "(b) probability vectors" in md
    assert "0.1517" in md and "0.2062" in md  # the paper's figures sit next to ours
    assert "### Why Tables I and II cannot be the headline" in md
    assert "![object reliability](reliability_objects.png)" in md


def test_the_gaming_checks_win_the_improper_readings(tmp_path: Path) -> None:
    """A constant one-hot vector wins reading (b); an argmax one-hot beats its own
    distribution under reading (a) when the model is sharp enough to be right."""
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    test = fx.graphs(6, 3, tax, mapping)
    predictor = Predictor.from_checkpoint(
        fx.train_tiny(tmp_path / "t.pt", epochs=20), taxonomy=tax, mapping=mapping
    )
    model = PredictorEstimator(predictor)
    const = evaluate_estimator(ConstantFirst(tax), test, tax)
    ours = evaluate_estimator(model, test, tax)
    argmax = evaluate_estimator(ArgmaxOneHot(model, tax), test, tax)
    w_b = "samples"
    assert (
        const["table_i"][w_b]["wasserstein"]["mean"] < ours["table_i"][w_b]["wasserstein"]["mean"]
    )
    assert argmax["wasserstein_indexed_category_mean"] <= ours["wasserstein_indexed_category_mean"]


def test_cli_train_then_evaluate_on_a_tiny_cache(tmp_path: Path) -> None:
    from model.data.dataset_cache import load_dataset
    from service.cli.main import main

    cache = write_tiny_cache(tmp_path / "ds.npz")
    ckpt = tmp_path / "c.pt"
    args = ["--dataset", str(cache), "--quiet"]
    assert main(["train", *args, "--out", str(ckpt), "--epochs", "3", "--hidden", "8"]) == 0
    out = tmp_path / "r"
    previous = fx.train_tiny(tmp_path / "prev.pt", epochs=2)
    assert (
        main(
            [
                "evaluate",
                *args,
                "--model-path",
                str(ckpt),
                "--previous-model-path",
                str(previous),
                "--bootstrap",
                "200",
                "--seed",
                "3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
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


def test_evaluate_regenerates_the_whole_report_with_the_sweep_of_its_folder(
    tmp_path: Path,
) -> None:
    """`ceci evaluate --out DIR` twice gives the same report, the sweep table of DIR/sweep.json
    included, and leaves sweep.json alone."""
    from service.cli.main import main

    cache = write_tiny_cache(tmp_path / "ds.npz")
    ckpt = fx.train_tiny(tmp_path / "t.pt", epochs=3)
    out = tmp_path / "reports"
    out.mkdir()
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
    argv = ["evaluate", "--dataset", str(cache), "--quiet", "--model-path", str(ckpt)]
    assert main([*argv, "--out", str(out)]) == 0
    first = (out / "report.md").read_text()
    assert "| stage_1 | 8 | 0.0 | 0.25000 | 2 | 3 |" in first
    assert "## Sweep details" in first and "## Training" in first
    assert main([*argv, "--out", str(out)]) == 0
    assert (out / "report.md").read_text() == first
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
    write_report(report, tax, tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "last shipped model: `" in md and "| last shipped model (version" in md
