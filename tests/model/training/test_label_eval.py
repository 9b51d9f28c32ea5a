"""The label evaluation's metrics and explanation faithfulness, on data made here."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from model.training.label_eval import brier, faithfulness_report, w_a
from tests.service.support import EXAMPLE_GRAPH


def test_w_a_is_scipys_wasserstein_on_the_affordance_index() -> None:
    rng = np.random.default_rng(0)
    p, t = rng.dirichlet(np.ones(3), 20), rng.dirichlet(np.ones(3), 20)
    support = np.arange(3.0)
    expected = [
        stats.wasserstein_distance(support, support, a, b) for a, b in zip(p, t, strict=True)
    ]
    assert w_a(p, t) == pytest.approx(expected)
    assert brier(p, t) == pytest.approx(((p - t) ** 2).sum(axis=1))


def test_top_attributed_deletions_move_the_estimate_more_than_random_ones() -> None:
    graph = SceneGraph.from_dict(json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8")))
    report = faithfulness_report(Predictor.from_checkpoint(), [graph])
    assert report["targets"] == 12
    assert report["max_attribution_error"] < 1e-5  # the batched deletions are exact
    assert report["ratio"] >= 3.0
