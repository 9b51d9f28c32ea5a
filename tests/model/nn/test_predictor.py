"""Predictor: output form, raw-label resolution, unknown labels, order and id invariance, the
same numbers as the network's own forward, the taxonomy it serves with, and no torch_geometric
import."""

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
    TaxonomyMismatchError,
    set_torch_threads,
)
from model.paths import V1_CHECKPOINT
from model.taxonomy.raw_mapping import parse_raw_mapping
from model.taxonomy.taxonomy import parse_taxonomy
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


# ----------------------------------------------------- the predictor vs the network's forward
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
    """The network's own [N, A] outputs: `distribution`, `success`, `room` (for the v1 GCN:
    only `distribution`), and the encoded graph."""
    from model.data.encoding import encode_graph
    from model.nn.categories import category_mask, category_softmax
    from model.nn.context import ContextNet, LabelLayout, context_inputs
    from model.nn.gcn import CECINet, normalized_adjacency

    tax = predictor.taxonomy
    enc = encode_graph(graph, tax, predictor.mapping)
    mask = category_mask([len(c.affordances) for c in tax.categories.values()])
    n, a = enc.num_nodes, tax.num_outputs
    with torch.no_grad():
        if isinstance(net, CECINet):
            logits = net(torch.as_tensor(enc.labels), normalized_adjacency(enc.edge_index, n))
            probs = category_softmax(logits, torch.as_tensor(enc.category), mask)
            return {"distribution": probs.double().numpy(), "enc": enc}
        assert isinstance(net, ContextNet)
        x = context_inputs(enc, LabelLayout.of(tax), net.config)
        out = net(x)
        cat = torch.as_tensor(x.obj_cat)
        result = {k: np.zeros((n, a)) for k in ("distribution", "success", "room")}
        result["distribution"][x.obj_rows] = category_softmax(out.distribution, cat, mask)
        result["success"][x.obj_rows] = torch.sigmoid(out.success) * mask[cat]
        result["room"][x.room_rows] = torch.sigmoid(out.room)
    return result | {"enc": enc}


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
    """The network's per-category distributions, per node."""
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
def test_predict_equals_the_networks_forward_on_random_graphs(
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
def test_shipped_checkpoint_predicts_as_its_network(shipped: Predictor, seed: int) -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(DEFAULT_CHECKPOINT, shipped.taxonomy).model
    g = _random_graph(100 + seed, _labels(shipped))
    _assert_same(shipped.predict(g).affordances, _reference_affordances(net, g, shipped))


def test_shipped_checkpoint_on_synthetic_building_matches_its_network(shipped: Predictor) -> None:
    from model.data.synthetic import SyntheticConfig, generate_building
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(DEFAULT_CHECKPOINT, shipped.taxonomy).model
    g = generate_building(SyntheticConfig.for_nodes(200), shipped.taxonomy)
    got = shipped.predict(g).affordances
    assert len(got) > 20
    _assert_same(got, _reference_affordances(net, g, shipped))


def test_predictor_from_a_network_equals_from_its_checkpoint(
    predictor: Predictor, tiny_path: Path
) -> None:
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


@pytest.mark.parametrize("path", [DEFAULT_CHECKPOINT, V1_CHECKPOINT], ids=["v2", "v1"])
def test_serving_imports_no_torch_geometric(path: Path) -> None:
    code = (
        "import sys\n"
        "from model.nn.predictor import Predictor\n"
        "from model.graph.scene_graph import Edge, Layer, Node, SceneGraph\n"
        f"p = Predictor.from_checkpoint({str(path)!r})\n"
        "g = SceneGraph([Node('b', Layer.BUILDING, 'building'), Node('r', Layer.ROOM, 'room'),"
        " Node('c', Layer.OBJECT, 'chair')], [Edge('b', 'r'), Edge('r', 'c')])\n"
        "pred = p.predict(g, use_labels=True, explain=True)\n"
        "print(sorted(pred.affordances), 'torch_geometric' in sys.modules,"
        " any(m.startswith('model.training') for m in sys.modules))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.split() == ["['c']", "False", "False"]


def test_set_torch_threads_sets_and_validates() -> None:
    before = torch.get_num_threads()
    try:
        set_torch_threads(1)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(ValueError, match=">= 1"):
        set_torch_threads(0)


# ----------------------------------------------------- the taxonomy it serves with
def _with_category(name: str, classes: list[str]) -> Any:
    """The packaged taxonomy plus one category (`classes` are added when new)."""
    tax = fx.taxonomy()
    data: dict[str, Any] = {
        "classes": [*tax.classes, *(c for c in classes if c not in tax.classes)],
        "structural_labels": list(tax.structural_labels),
        "categories": {
            n: {"classes": list(c.classes), "affordances": list(c.affordances)}
            for n, c in tax.categories.items()
        },
    }
    data["categories"][name] = {"classes": classes, "affordances": ["on", "off"]}
    return parse_taxonomy(data, source="grown.toml")


def test_a_taxonomy_with_a_new_category_serves_the_model_as_trained(tiny_path: Path) -> None:
    grown = _with_category("lighting", ["lamp", "lantern"])
    p = Predictor.from_checkpoint(tiny_path, taxonomy=grown, mapping=fx.raw_mapping(grown))
    assert list(p.taxonomy.categories) == list(fx.taxonomy().categories)
    assert any(
        "'lighting' (classes lamp, lantern) is unknown to model tiny 0" in n for n in p.notes
    )
    g = _graph()
    extra = [Node("l1", Layer.OBJECT, "lamp"), Node("l2", Layer.OBJECT, "lantern")]
    grown_graph = SceneGraph(
        [*g.nodes, *extra], [*g.edges, Edge("office", "l1"), Edge("bath", "l2")]
    )
    pred = p.predict(grown_graph)
    assert set(pred.affordances) == {"ch1", "ch2", "towel"}
    for node in ("l1", "l2"):
        assert any(
            f"node {node!r}" in w and "category 'lighting'" in w and "no estimate" in w
            for w in pred.warnings
        )


def test_a_mapping_for_a_contradicting_taxonomy_is_one_error(tiny_path: Path) -> None:
    tax = fx.taxonomy()
    data: dict[str, Any] = {
        "classes": list(tax.classes),
        "structural_labels": list(tax.structural_labels),
        "categories": {
            n: {"classes": list(c.classes), "affordances": list(c.affordances)}
            for n, c in tax.categories.items()
        },
    }
    data["categories"]["fabric"]["affordances"] = ["floor", "furniture", "window"]
    other = parse_taxonomy(data, source="edited.toml")
    mapping = parse_raw_mapping("raw_name\tclass\taffordances\tnote\n", other)
    with pytest.raises(TaxonomyMismatchError) as info:
        Predictor.from_checkpoint(tiny_path, taxonomy=tax, mapping=mapping)
    assert "edited.toml" in str(info.value)
    assert "category 'fabric' has affordances ['floor', 'furniture', 'window']" in str(info.value)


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
    inside = np.flatnonzero((enc.room >= 0) & (enc.category >= 0))
    np.maximum.at(bounded, enc.room[inside], ref["success"][inside])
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
def test_gcn_predicts_as_its_network(gcn: Predictor, gcn_path: Path, seed: int) -> None:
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
