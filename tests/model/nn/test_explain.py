"""Leave-one-out explanations: the batched deletions equal deleting each node for real."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from model.graph.scene_graph import Layer, SceneGraph
from model.nn.explain import ExplainLimitError
from model.nn.predictor import Predictor
from tests.service.support import EXAMPLE_GRAPH


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint()


@pytest.fixture(scope="module")
def graph() -> SceneGraph:
    return SceneGraph.from_dict(json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8")))


def without(g: SceneGraph, node_id: str) -> SceneGraph:
    nodes = [n for n in g.nodes if n.id != node_id]
    edges = [e for e in g.edges if node_id not in (e.source, e.target)]
    return SceneGraph(nodes, edges, g.metadata)


def test_every_reason_is_the_effect_of_deleting_that_node(
    predictor: Predictor, graph: SceneGraph
) -> None:
    big = replace(predictor.labels.explain_config, top_k=100)
    old, predictor.labels.explain_config = predictor.labels.explain_config, big
    try:
        pred = predictor.predict(graph, explain=True)
    finally:
        predictor.labels.explain_config = old
    base = predictor.predict(graph)
    # Explaining changes no estimate.
    assert (pred.affordances, pred.success) == (base.affordances, base.success)
    objects = [n.id for n in graph.nodes_in(Layer.OBJECT)]
    checked = 0
    for nid, expl in pred.explanations.items():
        assert expl.context_nodes == len(objects) - 1
        covered = sum(1 + r.same for r in expl.reasons)
        assert covered == expl.context_nodes  # every other object, once, in some group
        for r in expl.reasons:
            after = predictor.predict(without(graph, r.node)).success[nid]
            expected = {a: base.success[nid][a] - after[a] for a in after}
            assert r.effect == pytest.approx(expected, abs=2e-6)
            checked += 1
        sizes = [r.size for r in expl.reasons]
        assert sizes == sorted(sizes, reverse=True)
    assert checked > 100


def test_a_twin_is_explained_through_the_symmetric_copy(
    predictor: Predictor, graph: SceneGraph
) -> None:
    # chair_1 and chair_2 are both chairs in the office: each is the other's twin.
    base = predictor.predict(graph).success["chair_1"]
    after = predictor.predict(without(graph, "chair_2")).success["chair_1"]
    big = replace(predictor.labels.explain_config, top_k=100)
    old, predictor.labels.explain_config = predictor.labels.explain_config, big
    try:
        reasons = predictor.predict(graph, explain=True).explanations["chair_1"].reasons
    finally:
        predictor.labels.explain_config = old
    by_node = {r.node: r for r in reasons}
    assert "chair_2" in by_node and "chair_1" not in by_node
    effect = by_node["chair_2"].effect
    assert effect == pytest.approx({a: base[a] - after[a] for a in base}, abs=2e-6)


def test_top_k_and_focus_rank_the_reasons(predictor: Predictor, graph: SceneGraph) -> None:
    assert predictor.labels.explain_config.top_k == 5
    pred = predictor.predict(graph, explain=True, focus="stepped")
    for nid, expl in pred.explanations.items():
        assert len(expl.reasons) <= 5
        if pred.categories[nid] == "chair":
            steps = [abs(r.effect["stepped"]) for r in expl.reasons]
            assert steps == sorted(steps, reverse=True)


def test_with_labels_the_reasons_explain_the_pooled_estimate(
    predictor: Predictor, graph: SceneGraph
) -> None:
    pred = predictor.predict(graph, use_labels=True, explain=True)
    # the context estimate reads the other named objects; the label effect is the own label's
    mapping = predictor.labels.request_mapping(predictor.mapping, graph)[0]
    ctx = predictor.predict_with_encoding(graph, mapping, named=True)[0]
    expl = pred.explanations["stool_1"]  # a "bar stool": carried or stepped
    assert expl.label_effect is not None
    for a, d in expl.label_effect.items():
        assert d == pytest.approx(pred.success["stool_1"][a] - ctx.success["stool_1"][a])
    r = expl.reasons[0]
    after = predictor.predict(without(graph, r.node), use_labels=True).success["stool_1"]
    assert r.effect == pytest.approx(
        {a: pred.success["stool_1"][a] - after[a] for a in after}, abs=2e-6
    )


def test_graphs_over_the_bound_are_refused(predictor: Predictor, graph: SceneGraph) -> None:
    small = replace(predictor.labels.explain_config, max_nodes=10)
    old, predictor.labels.explain_config = predictor.labels.explain_config, small
    try:
        with pytest.raises(ExplainLimitError, match=r"up to 10 nodes \(CECI_EXPLAIN_MAX_NODES\)"):
            predictor.predict(graph, explain=True)
    finally:
        predictor.labels.explain_config = old


def test_a_graph_without_category_nodes_has_no_explanations(predictor: Predictor) -> None:
    g = SceneGraph.from_dict(
        {
            "nodes": [
                {"id": "r", "layer": "room", "label": "room"},
                {"id": "d", "layer": "object", "label": "desk"},
            ],
            "edges": [{"source": "r", "target": "d"}],
        }
    )
    assert predictor.predict(g, explain=True).explanations == {}
