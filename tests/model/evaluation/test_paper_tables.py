"""The paper's Tables I and II: both distance readings, moments, correlations and the gaming
checks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from model.evaluation.object_baselines import ClassPrior
from model.evaluation.paper_tables import (
    ArgmaxOneHot,
    ConstantFirst,
    PredictorEstimator,
    collect,
    distances,
    evaluate_estimator,
    moments,
    pearson_matrix,
)
from model.nn.predictor import Predictor
from tests.model import tiny_scenes as fx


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


def test_collect_keeps_only_labelled_nodes() -> None:
    tax = fx.taxonomy()
    mapping = fx.raw_mapping(tax)
    test = fx.graphs(3, 3, tax, mapping)
    nodes = collect(ClassPrior.fit(test, tax), test, tax)
    assert nodes.pred.shape == (fx.labelled_count(test), 3)
    assert np.allclose(nodes.truth.sum(1), 1.0)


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
