"""Predictor: output form, raw-label resolution, unknown labels, order and id invariance, and
the fast serving path: same numbers as the reference network, no torch_geometric import."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.predictor import (
    DEFAULT_CHECKPOINT,
    CheckpointError,
    Predictor,
    bound_rooms_by_objects,
)
from tests.model import tiny_scenes as fx


@pytest.fixture(scope="module")
def tiny_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fx.train_tiny(tmp_path_factory.mktemp("ckpt") / "tiny.pt", epochs=20)


@pytest.fixture(scope="module")
def predictor(tiny_path: Path) -> Predictor:
    tax = fx.taxonomy()
    return Predictor.from_checkpoint(tiny_path, taxonomy=tax, mapping=fx.raw_mapping(tax))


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


# ----------------------------------------------------- fast serving path vs the reference
def _random_graph(seed: int, labels: list[str]) -> SceneGraph:
    """A building with 1–3 rooms; objects (some through a place, some roomless) with random labels."""
    rng = np.random.default_rng(seed)
    nodes = [Node("b", Layer.BUILDING, "building")]
    edges: list[Edge] = []
    for r in range(int(rng.integers(1, 4))):
        nodes.append(Node(f"r{r}", Layer.ROOM, "room"))
        edges.append(Edge("b", f"r{r}"))
        holder = f"r{r}"
        if rng.random() < 0.5:
            nodes.append(Node(f"p{r}", Layer.PLACE, "place"))
            edges.append(Edge(holder, f"p{r}"))
            holder = f"p{r}"
        for k in range(int(rng.integers(1, 4))):
            label = labels[int(rng.integers(len(labels)))]
            nodes.append(Node(f"o{r}_{k}", Layer.OBJECT, label))
            edges.append(Edge(holder if rng.random() < 0.8 else f"r{r}", f"o{r}_{k}"))
    nodes.append(Node("loose", Layer.OBJECT, labels[int(rng.integers(len(labels)))]))
    edges.append(Edge("b", "loose"))
    nodes.append(Node("seat", Layer.OBJECT, "chair"))  # at least one node with a category
    edges.append(Edge("r0", "seat"))
    return SceneGraph(nodes, edges)


def _reference_arrays(net: object, graph: SceneGraph, predictor: Predictor) -> dict[str, Any]:
    """The reference network's [N, A] outputs: `distribution`, `success`, `room` (for the v1
    GCN through `model.nn.network.predict`: only `distribution`), and the encoded graph."""
    from model.data.encoding import encode_graph
    from model.nn.context import ContextNet, LabelLayout, reference_outputs
    from model.nn.network import category_mask, graph_data, predict

    tax = predictor.taxonomy
    enc = encode_graph(graph, tax, predictor.mapping)
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    if isinstance(net, ContextNet):
        out = reference_outputs(net, enc, LabelLayout.of(tax), mask)
        return {k: v.astype(np.float64) for k, v in out.items()} | {"enc": enc}
    probs = predict(net, graph_data(enc), mask).to(torch.float64).numpy()  # type: ignore[arg-type]
    return {"distribution": probs, "enc": enc}


def _per_node(
    arrays: dict[str, Any], predictor: Predictor, key: str = "distribution"
) -> dict[str, dict[str, float]]:
    """node id → {affordance: value} of one reference output, for rows with a category."""
    tax = predictor.taxonomy
    enc, probs = arrays["enc"], arrays[key]
    slices = list(tax.output_slices.values())
    names = list(tax.categories)
    out: dict[str, dict[str, float]] = {}
    for i, nid in enumerate(enc.node_ids):
        c = int(enc.category[i])
        if c >= 0:
            affs = tax.categories[names[c]].affordances
            out[nid] = dict(zip(affs, probs[i, slices[c]].tolist(), strict=True))
    return out


def _reference_affordances(
    net: object, graph: SceneGraph, predictor: Predictor
) -> dict[str, dict[str, float]]:
    """The reference network's per-category distributions, per node."""
    return _per_node(_reference_arrays(net, graph, predictor), predictor)


def _assert_same(got: dict[str, dict[str, float]], ref: dict[str, dict[str, float]]) -> None:
    assert ref and list(got) == list(ref)
    for nid, dist in ref.items():
        assert list(got[nid]) == list(dist)
        assert np.allclose(list(got[nid].values()), list(dist.values()), atol=1e-5, rtol=0), nid


def _labels(p: Predictor) -> list[str]:
    extra = ["office chair", "bath towel", "wall", "flux capacitor", "room", "building"]
    return [*p.taxonomy.classes, *extra]


@pytest.mark.parametrize("seed", range(6))
def test_predict_equals_reference_network_on_random_graphs(
    predictor: Predictor, tiny_path: Path, seed: int
) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(tiny_path, predictor.taxonomy).model
    g = _random_graph(seed, _labels(predictor))
    _assert_same(predictor.predict(g).affordances, _reference_affordances(net, g, predictor))


@pytest.mark.parametrize("seed", range(6))
def test_classes_are_every_object_resolving_to_a_class(predictor: Predictor, seed: int) -> None:

    g = _random_graph(seed, _labels(predictor))
    expected = {}
    for n in g.nodes:
        cls, _ = predictor.mapping.resolve_object(n.label, n.raw_label)
        if n.layer is Layer.OBJECT and cls in predictor.taxonomy.classes:
            expected[n.id] = cls
    assert predictor.predict(g).classes == expected


@pytest.fixture(scope="module")
def shipped() -> Predictor:
    if not DEFAULT_CHECKPOINT.is_file():
        pytest.skip(f"{DEFAULT_CHECKPOINT} not present")
    return Predictor.from_checkpoint()


@pytest.mark.parametrize("seed", range(4))
def test_shipped_checkpoint_predicts_as_reference_network(shipped: Predictor, seed: int) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(DEFAULT_CHECKPOINT, shipped.taxonomy).model
    g = _random_graph(100 + seed, _labels(shipped))
    _assert_same(shipped.predict(g).affordances, _reference_affordances(net, g, shipped))


def test_shipped_checkpoint_on_synthetic_building_matches_reference(shipped: Predictor) -> None:
    from model.data.synthetic import SyntheticConfig, generate_building
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(DEFAULT_CHECKPOINT, shipped.taxonomy).model
    g = generate_building(SyntheticConfig.for_nodes(200), shipped.taxonomy)
    got = shipped.predict(g).affordances
    assert len(got) > 20
    _assert_same(got, _reference_affordances(net, g, shipped))


def test_predictor_from_a_reference_network_folds_it(predictor: Predictor, tiny_path: Path) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(tiny_path, predictor.taxonomy).model
    other = Predictor(net, predictor.taxonomy, predictor.mapping, predictor.info)
    g = _random_graph(7, _labels(predictor))
    _assert_same(other.predict(g).affordances, predictor.predict(g).affordances)


def test_forward_probs_is_float64_and_zero_outside_each_category(predictor: Predictor) -> None:
    from model.data.encoding import encode_graph

    enc = encode_graph(_graph(), predictor.taxonomy, predictor.mapping)
    probs = predictor.forward_probs(enc)
    assert probs.dtype == np.float64 and probs.shape == (enc.num_nodes, 12)
    has = enc.category >= 0
    assert np.allclose(probs[has].sum(axis=1), 1.0, atol=1e-6)
    assert not probs[~has].any()


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda raw: raw["model"].pop("room_hidden.bias"), "room_hidden.bias: missing"),
        (lambda raw: raw["model"].update(extra=torch.zeros(1)), "extra: unexpected key"),
        (
            lambda raw: raw["model"].update({"success_scale": torch.zeros(3)}),
            "success_scale: shape (3,)",
        ),
    ],
    ids=["missing", "unexpected", "shape"],
)
def test_weights_not_fitting_config_raise_checkpoint_error(
    tiny_path: Path, tmp_path: Path, change: Any, needle: str
) -> None:
    raw = torch.load(tiny_path, weights_only=True)
    change(raw)
    bad = tmp_path / "bad.pt"
    torch.save(raw, bad)
    tax = fx.taxonomy()
    with pytest.raises(CheckpointError, match="weights do not fit") as info:
        Predictor.from_checkpoint(bad, taxonomy=tax, mapping=fx.raw_mapping(tax))
    assert needle in str(info.value)


def test_serving_imports_no_torch_geometric() -> None:
    code = (
        "import sys\n"
        "from model.nn.predictor import Predictor\n"
        "from model.graph.scene_graph import Edge, Layer, Node, SceneGraph\n"
        "p = Predictor.from_checkpoint()\n"
        "g = SceneGraph([Node('b', Layer.BUILDING, 'building'), Node('r', Layer.ROOM, 'room'),"
        " Node('c', Layer.OBJECT, 'chair')], [Edge('b', 'r'), Edge('r', 'c')])\n"
        "pred = p.predict(g)\n"
        "print(sorted(pred.affordances), 'torch_geometric' in sys.modules,"
        " 'model.nn.network' in sys.modules)\n"
    )
    if not DEFAULT_CHECKPOINT.is_file():
        pytest.skip(f"{DEFAULT_CHECKPOINT} not present")
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.split() == ["['c']", "False", "False"]


# ----------------------------------------------------- v2 estimates: success and rooms
def _assert_close(got: dict[str, dict[str, float]], ref: dict[str, dict[str, float]]) -> None:
    assert ref and list(got) == list(ref)
    for nid, values in ref.items():
        assert list(got[nid]) == list(values)
        assert np.allclose(list(got[nid].values()), list(values.values()), atol=1e-5, rtol=0), nid


@pytest.mark.parametrize("seed", range(4))
def test_success_and_rooms_equal_the_reference_network(
    predictor: Predictor, tiny_path: Path, seed: int
) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(tiny_path, predictor.taxonomy).model
    g = _random_graph(seed, _labels(predictor))
    ref = _reference_arrays(net, g, predictor)
    pred = predictor.predict(g)
    _assert_close(pred.success, _per_node(ref, predictor, "success"))
    enc = ref["enc"]
    rooms = [nid for nid, lab in zip(enc.node_ids, enc.labels, strict=True) if lab == 45]
    assert list(pred.rooms) == rooms  # every room, in input order
    slices = predictor.taxonomy.output_slices
    # Served rooms are at least each of their objects' success (the coherence bound).
    bounded = ref["room"].copy()
    bound_rooms_by_objects(enc, ref["success"], bounded)
    for r in rooms:
        row = enc.node_ids.index(r)
        for cat, values in pred.rooms[r].items():
            assert tuple(values) == predictor.taxonomy.categories[cat].affordances
            expected = bounded[row, slices[cat]]
            assert np.allclose(list(values.values()), expected, atol=1e-5, rtol=0)


def test_forward_arrays_match_predict(predictor: Predictor) -> None:
    g = _random_graph(3, _labels(predictor))
    enc = predictor.encode(g)
    est = predictor.forward_all(enc)
    pred = predictor.predict(g)
    assert est.success.shape == est.rooms.shape == (enc.num_nodes, 12)
    slices = predictor.taxonomy.output_slices
    for nid, values in pred.success.items():
        i = enc.node_ids.index(nid)
        s = slices[pred.categories[nid]]
        assert np.allclose(est.success[i, s], list(values.values()), atol=1e-6)
        outside = np.ones(12, dtype=bool)
        outside[s] = False
        assert not est.success[i, outside].any()
        assert np.allclose(est.distribution[i, s], list(pred.affordances[nid].values()), atol=1e-6)
    for rid, cats in pred.rooms.items():
        i = enc.node_ids.index(rid)
        flat = [p for values in cats.values() for p in values.values()]
        assert np.allclose(est.rooms[i], flat, atol=1e-6)
    not_room = np.ones(enc.num_nodes, dtype=bool)
    not_room[[enc.node_ids.index(r) for r in pred.rooms]] = False
    assert not est.rooms[not_room].any()
    assert np.array_equal(predictor.forward_success(enc), est.success)
    assert np.array_equal(predictor.forward_rooms(enc), est.rooms)


def test_success_is_a_probability_per_affordance_not_a_distribution(predictor: Predictor) -> None:
    pred = predictor.predict(_graph())
    assert set(pred.success) == set(pred.affordances)
    for values in pred.success.values():
        assert all(0.0 <= p <= 1.0 for p in values.values())
    assert predictor.has_success_head


def test_unknown_objects_do_not_move_any_estimate(predictor: Predictor) -> None:
    """`unknown="drop"`: objects with no class are left out of every count, so adding them
    changes nothing, exactly."""
    base = _graph()
    keep = [n for n in base.nodes if n.id != "gizmo"]
    clean = SceneGraph(keep, [e for e in base.edges if "gizmo" not in (e.source, e.target)])
    more = [*base.nodes, Node("junk", Layer.OBJECT, "wall"), Node("x2", Layer.OBJECT, "???")]
    noisy = SceneGraph(more, [*base.edges, Edge("office", "junk"), Edge("b", "x2")])
    a, b, c = (predictor.predict(g) for g in (clean, base, noisy))
    assert a.success == b.success == c.success
    assert a.rooms == b.rooms == c.rooms
    assert a.affordances == c.affordances


def test_room_types_are_read_from_room_labels(predictor: Predictor) -> None:
    nodes = [Node("b", Layer.BUILDING, "building"), Node("r", Layer.ROOM, "room")]
    nodes += [Node("c", Layer.OBJECT, "chair")]
    plain = SceneGraph(nodes, [Edge("b", "r"), Edge("r", "c")])
    typed_nodes = [*nodes[:1], Node("r", Layer.ROOM, "Kitchen"), nodes[2]]
    typed = SceneGraph(typed_nodes, [Edge("b", "r"), Edge("r", "c")])
    assert predictor.encode(typed).room_label.tolist() == [-1, 2, -1]  # type: ignore[union-attr]
    assert predictor.encode(plain).room_label.tolist() == [-1, -1, -1]  # type: ignore[union-attr]
    assert predictor.predict(plain).success != predictor.predict(typed).success


# ----------------------------------------------------- the v1 GCN through the same Predictor
@pytest.fixture(scope="module")
def gcn_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return fx.train_tiny_gcn(tmp_path_factory.mktemp("gcn") / "gcn.pt", epochs=5)


@pytest.fixture(scope="module")
def gcn(gcn_path: Path) -> Predictor:
    tax = fx.taxonomy()
    return Predictor.from_checkpoint(gcn_path, taxonomy=tax, mapping=fx.raw_mapping(tax))


@pytest.mark.parametrize("seed", range(3))
def test_gcn_predicts_as_its_reference_network(gcn: Predictor, gcn_path: Path, seed: int) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(gcn_path, gcn.taxonomy).model
    g = _random_graph(seed, _labels(gcn))
    _assert_same(gcn.predict(g).affordances, _reference_affordances(net, g, gcn))


def test_gcn_success_is_its_distribution_and_rooms_the_independence_product(gcn: Predictor) -> None:
    g = _graph()
    pred = gcn.predict(g)
    assert not gcn.has_success_head
    assert pred.success == pred.affordances
    assert list(pred.rooms) == ["office", "bath"]
    chairs = [pred.affordances[n] for n in ("ch1", "ch2")]
    for aff in ("dragged", "carried", "stepped"):
        expected = 1 - (1 - chairs[0][aff]) * (1 - chairs[1][aff])
        assert pred.rooms["office"]["chair"][aff] == pytest.approx(expected, abs=1e-6)
        assert pred.rooms["bath"]["chair"][aff] == 0.0  # no chair observed there
    towel = pred.affordances["towel"]
    assert pred.rooms["bath"]["fabric"] == pytest.approx(towel, abs=1e-6)
    enc = gcn.encode(g)
    est = gcn.forward_all(enc)
    assert np.array_equal(est.success, est.distribution)
    assert est.rooms[enc.node_ids.index("office"), 0] == pytest.approx(
        pred.rooms["office"]["chair"]["dragged"], abs=1e-6
    )


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        (lambda raw: raw["model"].pop("convs.2.bias"), "convs.2.bias: missing"),
        (
            lambda raw: raw["model"].update({"norms.0.weight": torch.zeros(3)}),
            "norms.0.weight: shape (3,)",
        ),
    ],
    ids=["missing", "shape"],
)
def test_gcn_weights_not_fitting_config_raise_checkpoint_error(
    gcn_path: Path, tmp_path: Path, change: Any, needle: str
) -> None:
    raw = torch.load(gcn_path, weights_only=True)
    change(raw)
    bad = tmp_path / "bad.pt"
    torch.save(raw, bad)
    with pytest.raises(CheckpointError, match="weights do not fit") as info:
        Predictor.from_checkpoint(bad, taxonomy=fx.taxonomy())
    assert needle in str(info.value)


@pytest.mark.parametrize("use_labels", [False, True])
def test_a_room_is_at_least_as_likely_as_each_of_its_objects(
    predictor: Predictor, use_labels: bool
) -> None:
    g = _random_graph(5, _labels(predictor))
    pred = predictor.predict(g, use_labels=use_labels)
    checked = 0
    for nid, success in pred.success.items():
        room = g.room_of(nid)
        if room is None:
            continue
        for a, p in success.items():
            assert pred.rooms[room][pred.categories[nid]][a] >= p
            checked += 1
    assert checked > 5
    enc = predictor.encode(g)
    est = predictor.forward_all(enc)
    inside = np.flatnonzero((enc.room >= 0) & (enc.category >= 0))
    assert (est.rooms[enc.room[inside]] >= est.success[inside]).all()
