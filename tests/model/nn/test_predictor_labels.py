"""`Predictor.predict(graph, use_labels=True)`: label evidence and the open vocabulary."""

from __future__ import annotations

import importlib.util
import json
from typing import Any

import pytest

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from tests.service.support import EXAMPLE_GRAPH


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint()


def example(extra_nodes: list[dict[str, Any]] = (), room: str = "kitchen") -> SceneGraph:  # type: ignore[assignment]
    data = json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8"))
    data["nodes"] += extra_nodes
    data["edges"] += [{"source": room, "target": n["id"]} for n in extra_nodes]
    return SceneGraph.from_dict(data)


def test_without_labels_the_prediction_is_the_context_one(predictor: Predictor) -> None:
    g = example()
    plain = predictor.predict(g)
    assert predictor.predict(g, use_labels=False) == plain
    assert plain.sources == {} and plain.explanations == {}


def test_an_office_chair_is_dragged_even_in_a_kitchen(predictor: Predictor) -> None:
    g = example([{"id": "oc", "layer": "object", "label": "chair", "raw_label": "office chair"}])
    ctx = predictor.predict(g).success["oc"]  # the calibrated P(affords a) the planner ranks by
    lab = predictor.predict(g, use_labels=True)
    assert ctx["carried"] > ctx["dragged"] + 0.2  # the kitchen alone says carried
    assert lab.affordances["oc"]["dragged"] >= 0.9 and lab.success["oc"]["dragged"] >= 0.9
    assert lab.sources["oc"] == "label"


def test_a_plain_chair_keeps_its_context_estimate(predictor: Predictor) -> None:
    """A plain chair has no label to pool: its estimate is the context's, which (for a network
    reading evidence) knows what the other named objects say."""
    g = example([{"id": "c", "layer": "object", "label": "chair"}])
    lab = predictor.predict(g, use_labels=True)
    mapping = predictor.labels.request_mapping(predictor.mapping, g)[0]
    ctx = predictor.predict_with_encoding(g, mapping, named=True)[0]
    assert lab.sources["c"] == "context"
    assert lab.affordances["c"] == ctx.affordances["c"]
    assert lab.success["c"] == ctx.success["c"]
    assert set(lab.sources) == set(lab.affordances)
    if predictor.reads_evidence:  # the named neighbours move it
        assert lab.success["c"] != predictor.predict(g).success["c"]


def test_a_stool_is_carried_or_stepped_as_annotated(predictor: Predictor) -> None:
    lab = predictor.predict(example(), use_labels=True)
    stool = lab.affordances["stool_1"]  # raw_label "bar stool": carried, stepped
    assert lab.sources["stool_1"] == "label+context"
    assert stool["dragged"] < 0.01
    assert stool["carried"] == pytest.approx(0.5, abs=0.1)


@pytest.mark.skipif(importlib.util.find_spec("wordllama") is None, reason="no wordllama")
def test_an_unknown_label_goes_through_the_open_vocabulary(predictor: Predictor) -> None:
    node = {"id": "bin_x", "layer": "object", "label": "white plastic bin"}
    g = example([node])
    ctx, lab = predictor.predict(g), predictor.predict(g, use_labels=True)
    assert "bin_x" not in ctx.affordances  # unknown without labels
    assert any("'bin_x'" in w and "is unknown" in w for w in ctx.warnings)
    assert lab.categories["bin_x"] == "container_solids"
    assert lab.sources["bin_x"] == "label+context"  # "bin" is annotated garbage
    assert lab.affordances["bin_x"]["garbage"] > ctx.affordances["trash_1"]["garbage"]
    notes = [w for w in lab.warnings if "by the open vocabulary" in w]
    assert len(notes) == 1 and notes[0].startswith("label 'white plastic bin' → container_solids")
    assert "similarity 0." in notes[0] and "'bin_x'" in notes[0]


def test_without_the_embedding_unknown_labels_say_why(
    predictor: Predictor, monkeypatch: pytest.MonkeyPatch
) -> None:
    fresh = Predictor(predictor.model, predictor.taxonomy, predictor.mapping, predictor.info)
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    g = example([{"id": "x", "layer": "object", "label": "rolling desk seat"}])
    lab = fresh.predict(g, use_labels=True)
    assert "x" not in lab.affordances
    assert any(w.startswith("open-vocabulary labels are off:") for w in lab.warnings)
