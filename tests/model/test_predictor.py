"""Predictor: output form, raw-label resolution, unknown labels, order and id invariance."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from model.predictor import Predictor
from model.scene_graph import Edge, Layer, Node, SceneGraph
from tests.model import ceci_fixtures as fx


@pytest.fixture(scope="module")
def predictor(tmp_path_factory: pytest.TempPathFactory) -> Predictor:
    path = fx.train_tiny(tmp_path_factory.mktemp("ckpt") / "tiny.pt", epochs=20)
    tax = fx.taxonomy()
    return Predictor.from_checkpoint(path, taxonomy=tax, mapping=fx.raw_mapping(tax))


def _graph() -> SceneGraph:
    nodes = [
        Node("b", Layer.BUILDING, "building"),
        Node("office", Layer.ROOM, "room"),
        Node("desk1", Layer.OBJECT, "desk"),
        Node("mon", Layer.OBJECT, "monitor"),
        Node("ch1", Layer.OBJECT, "chair"),
        Node("ch2", Layer.OBJECT, "office chair"),  # raw label, resolved through the mapping
        Node("bath", Layer.ROOM, "room"),
        Node("wc", Layer.OBJECT, "toilet"),
        Node("towel", Layer.OBJECT, "fabric"),
        Node("gizmo", Layer.OBJECT, "flux capacitor"),
    ]
    parent = {"office": "b", "bath": "b", "desk1": "office", "mon": "office", "ch1": "office"}
    parent |= {"ch2": "office", "wc": "bath", "towel": "bath", "gizmo": "bath"}
    return SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])


def test_prediction_covers_category_nodes_with_distributions(predictor: Predictor) -> None:
    pred = predictor.predict(_graph())
    assert list(pred.affordances) == ["ch1", "ch2", "towel"]
    assert pred.categories == {"ch1": "chair", "ch2": "chair", "towel": "fabric"}
    for nid, dist in pred.affordances.items():
        affs = predictor.taxonomy.categories[pred.categories[nid]].affordances
        assert tuple(dist) == affs
        assert sum(dist.values()) == pytest.approx(1.0, abs=1e-6)
        assert all(p >= 0 for p in dist.values())


def test_classes_resolve_raw_labels_and_omit_unknown(predictor: Predictor) -> None:
    pred = predictor.predict(_graph())
    assert pred.classes["ch2"] == "chair"
    assert pred.classes["desk1"] == "desk"
    assert "gizmo" not in pred.classes
    assert "b" not in pred.classes and "office" not in pred.classes


def test_unknown_label_warns_naming_the_node_and_keeps_going(predictor: Predictor) -> None:
    pred = predictor.predict(_graph())
    assert any("'gizmo'" in w and "unknown" in w for w in pred.warnings)
    assert "towel" in pred.affordances


def test_same_numbers_whatever_node_order_or_ids(predictor: Predictor) -> None:
    g = _graph()
    rng = np.random.default_rng(0)
    order = rng.permutation(len(g.nodes))
    rename = {n.id: f"n{i:02d}" for i, n in enumerate(g.nodes[j] for j in order)}
    nodes = [
        Node(rename[n.id], n.layer, n.label, n.position, n.raw_label)
        for n in (g.nodes[j] for j in order)
    ]
    edges = [Edge(rename[e.source], rename[e.target]) for e in reversed(g.edges)]
    base, other = predictor.predict(g), predictor.predict(SceneGraph(nodes, edges))
    assert set(other.affordances) == {rename[n] for n in base.affordances}
    for nid, dist in base.affordances.items():
        got = other.affordances[rename[nid]]
        assert np.allclose(list(dist.values()), list(got.values()), atol=1e-6)


def test_graph_without_category_nodes_gives_empty_prediction(predictor: Predictor) -> None:
    g = SceneGraph(
        [Node("b", Layer.BUILDING, "building"), Node("r", Layer.ROOM, "room")], [Edge("b", "r")]
    )
    pred = predictor.predict(g)
    assert pred.affordances == {} and pred.categories == {}


def test_model_info_hashes_the_checkpoint_file(
    predictor: Predictor, tmp_path_factory: pytest.TempPathFactory
) -> None:
    path = fx.train_tiny(tmp_path_factory.mktemp("again") / "t.pt", epochs=1)
    tax = fx.taxonomy()
    p = Predictor.from_checkpoint(path, taxonomy=tax, mapping=fx.raw_mapping(tax))
    assert p.info.sha256 == hashlib.sha256(Path(path).read_bytes()).hexdigest()
    assert (p.info.name, p.info.version) == ("tiny", "0")
