"""The label evaluation's explanation faithfulness, on data made here."""

from __future__ import annotations

import json

from model.evaluation.label_eval import faithfulness_report
from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from tests.service.support import EXAMPLE_GRAPH


def test_top_attributed_deletions_move_the_estimate_more_than_random_ones() -> None:
    graph = SceneGraph.from_dict(json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8")))
    report = faithfulness_report(Predictor.from_checkpoint(), [graph])
    assert report["targets"] == 12
    assert report["max_attribution_error"] < 1e-5  # the batched deletions are exact
    assert report["ratio"] >= 3.0
