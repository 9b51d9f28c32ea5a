"""A request's label work is bounded and stoppable: at most `max_lookups` distinct unknown labels
go to the open vocabulary (the rest stay unknown, with a warning), and `Predictor.predict`
raises WorkCancelled from its budget."""

from __future__ import annotations

import importlib.util
import threading

import pytest

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from model.work_budget import WorkBudget, WorkCancelled

pytestmark = pytest.mark.skipif(
    importlib.util.find_spec("wordllama") is None, reason="wordllama is not installed"
)


def _graph(labels: list[str]) -> SceneGraph:
    nodes = [
        {"id": "b", "layer": "building", "label": "building"},
        {"id": "r", "layer": "room", "label": "office"},
    ]
    edges = [{"source": "b", "target": "r"}]
    for i, label in enumerate(labels):
        nodes.append({"id": f"o{i}", "layer": "object", "label": label})
        edges.append({"source": "r", "target": f"o{i}"})
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges})


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    p = Predictor.from_checkpoint()
    p.labels.warm(p.mapping)
    return p


def test_lookups_beyond_the_bound_stay_unknown_with_a_warning(predictor: Predictor) -> None:
    predictor.labels.max_lookups = 2
    try:
        graph = _graph(
            ["rolling desk seat", "office swivel seat", "zzqx flurb", "blorptastic gizmo"]
        )
        mapping, found, notes = predictor.labels.request_mapping(predictor.mapping, graph)
        assert list(found) == ["rolling desk seat", "office swivel seat"]
        assert notes == [
            "2 label(s) stay unknown: the open vocabulary looks up at most 2 distinct labels "
            "per request"
        ]
        assert mapping.resolve("blorptastic gizmo").cls is None  # past the bound: not looked up
        prediction = predictor.predict(graph, use_labels=True)
        assert any("at most 2 distinct labels" in w for w in prediction.warnings)
    finally:
        predictor.labels.max_lookups = 4096


def test_a_cancelled_budget_stops_the_prediction(predictor: Predictor) -> None:
    budget = WorkBudget(cancel=threading.Event())
    budget.cancel.set()  # type: ignore[union-attr]
    graph = _graph(["chair", "table"])
    with pytest.raises(WorkCancelled):
        predictor.predict(graph, use_labels=True, budget=budget)
    with pytest.raises(WorkCancelled):
        predictor.predict(graph, explain=True, budget=budget)
    assert predictor.predict(graph, use_labels=True, budget=WorkBudget()).affordances
