"""The v2 network's inputs (counts, positions, room types, unknown objects), its heads, and its
shortcut of running each distinct (class, room, building) once."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import model.nn.context as context_module
from model.data.encoding import EncodedGraph, encode_graph
from model.data.synthetic import SyntheticConfig, generate_building
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.categories import category_mask, category_softmax
from model.nn.config import ContextConfig
from model.nn.context import (
    DROPOUT_SITES,
    ContextInputError,
    ContextInputs,
    ContextNet,
    LabelLayout,
    collate,
    context_inputs,
    hazard_logit,
    room_type_mix,
)
from model.taxonomy.raw_mapping import load_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy
from tests.model import tiny_scenes as fx


def _graph() -> SceneGraph:
    nodes = [
        Node("b", Layer.BUILDING, "building"),
        Node("k", Layer.ROOM, "Kitchen"),
        Node("o", Layer.ROOM, "room"),
        Node("c1", Layer.OBJECT, "chair"),
        Node("c2", Layer.OBJECT, "chair"),
        Node("st", Layer.OBJECT, "stove"),
        Node("w", Layer.OBJECT, "wall"),  # dropped by the mapping: unknown
        Node("d", Layer.OBJECT, "desk"),
        Node("t", Layer.OBJECT, "fabric"),  # in no room
    ]
    parent = {"k": "b", "o": "b", "c1": "k", "c2": "k", "st": "k", "w": "k", "d": "o", "t": "b"}
    return SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])


def _inputs(unknown: str = "drop"):  # type: ignore[no-untyped-def]
    tax = fx.taxonomy()
    enc = encode_graph(_graph(), tax, fx.raw_mapping(tax))
    cfg = ContextConfig(unknown=unknown)
    return tax, enc, cfg, context_inputs(enc, LabelLayout.of(tax), cfg)


def test_rooms_and_buildings_count_their_objects_classes() -> None:
    tax, enc, cfg, x = _inputs()
    idx = tax.label_index()
    assert enc.node_ids[x.room_rows[0]] == "k" and enc.node_ids[x.room_rows[1]] == "o"
    counts = np.expm1(x.room_x[:, : cfg.num_classes])  # [R, classes]
    assert counts[0, idx["chair"]] == pytest.approx(2) and counts[0, idx["stove"]] == 1
    assert counts[0].sum() == pytest.approx(3)  # the wall is left out
    assert np.expm1(x.room_x[0, -1]) == pytest.approx(3)  # total
    assert counts[1, idx["desk"]] == pytest.approx(1)
    b = np.expm1(x.bldg_x[0])
    assert b[idx["fabric"]] == pytest.approx(1) and b[: cfg.num_classes].sum() == pytest.approx(5)
    assert b[-1] == pytest.approx(2)  # rooms
    assert x.room_type.tolist() == [2, -1]  # kitchen, untyped
    assert x.room_bld.tolist() == [0, 0]


def test_objects_with_a_category_get_outputs_with_their_room_and_building() -> None:
    _, enc, _, x = _inputs()
    assert [enc.node_ids[i] for i in x.obj_rows] == ["c1", "c2", "t"]
    assert x.obj_room.tolist() == [0, 0, -1]
    assert x.obj_bld.tolist() == [0, 0, 0]
    assert x.obj_cat.tolist() == [0, 0, 1]


def test_unknown_input_mode_counts_them_in_an_extra_column() -> None:
    _, _, cfg, x = _inputs("input")
    assert cfg.count_columns == 46 and x.room_x.shape == (2, 47)
    assert np.expm1(x.room_x[0, 45]) == pytest.approx(1)  # the wall
    assert np.expm1(x.room_x[0, -1]) == pytest.approx(4)


def test_collate_shifts_positions_and_keeps_none() -> None:
    _, _, _, x = _inputs()
    both = collate([x, x])
    assert both.room_bld.tolist() == [0, 0, 1, 1]
    assert both.obj_room.tolist() == [0, 0, -1, 2, 2, -1]
    assert both.obj_bld.tolist() == [0, 0, 0, 1, 1, 1]


def test_bad_labels_are_a_context_input_error() -> None:
    tax, enc, cfg, _ = _inputs()
    enc.labels = enc.labels.copy()
    enc.labels[0] = 99
    with pytest.raises(ContextInputError, match="labels must lie within"):
        context_inputs(enc, LabelLayout.of(tax), cfg)


def test_hazard_logit_is_the_logit_of_one_minus_exp_minus_h() -> None:
    h = torch.tensor([1e-3, 0.1, 1.0, 5.0, 20.0], dtype=torch.float64)
    p = 1 - torch.exp(-h)
    assert torch.allclose(hazard_logit(h), torch.log(p / (1 - p)), rtol=1e-9, atol=1e-6)
    assert torch.isfinite(
        hazard_logit(torch.tensor([0.0, 1e4]))
    ).all()  # where the naive form fails


def test_outputs_cover_category_objects_and_rooms_see_unobserved_objects() -> None:
    _, _, cfg, x = _inputs()
    torch.manual_seed(0)
    net = ContextNet(cfg).eval()
    with torch.no_grad():
        out = net(x)
    cat = torch.as_tensor(x.obj_cat)
    dist = category_softmax(out.distribution, cat, category_mask(cfg.category_sizes))
    assert out.distribution.shape == out.success.shape == (3, 12)  # c1, c2, t
    assert torch.allclose(dist.sum(1), torch.ones(3), atol=1e-6)
    assert torch.equal(dist > 0, category_mask(cfg.category_sizes)[cat])
    assert out.room.shape == (2, 12)  # every room, fabric never observed there included
    assert (torch.sigmoid(out.room) > 0).all()


def test_class_type_term_adds_its_cell_only_where_the_room_has_a_type() -> None:
    tax, enc, _, _ = _inputs()
    cfg = ContextConfig(class_type_term=True)
    x = context_inputs(enc, LabelLayout.of(tax), cfg)
    torch.manual_seed(0)
    net = ContextNet(cfg).eval()
    assert not net.class_type.weight.any()  # starts as the plain network
    base = net(x).success.detach()
    with torch.no_grad():
        net.class_type.weight.normal_()
    delta = (net(x).success.detach() - base).numpy()  # [M, A]
    kitchen = int(x.room_type[list(x.room_rows).index(enc.node_ids.index("k"))])
    assert kitchen >= 0
    for i, row in enumerate(x.obj_rows.tolist()):
        name = enc.node_ids[row]
        if name in ("c1", "c2", "st"):  # in the kitchen
            cell = int(x.obj_label[i]) * cfg.num_room_types + kitchen
            want = net.class_type.weight[cell].detach().numpy() * net.success_scale.numpy()
            assert np.allclose(delta[i], want, atol=1e-6), name
        else:  # the desk (untyped room) and the roomless fabric
            assert not delta[i].any(), name


def _tie_graph(label: str) -> SceneGraph:
    nodes = [
        Node("b", Layer.BUILDING, "building"),
        Node("t", Layer.ROOM, label),
        Node("k", Layer.ROOM, "kitchen"),
        Node("c1", Layer.OBJECT, "chair"),
        Node("c2", Layer.OBJECT, "chair"),
    ]
    parent = {"t": "b", "k": "b", "c1": "t", "c2": "k"}
    return SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])


def test_a_composite_room_reads_as_the_mean_of_its_types() -> None:
    tax = fx.taxonomy()
    enc = encode_graph(_tie_graph("Tie: Kitchen & Office"), tax, fx.raw_mapping(tax))
    on = ContextConfig(class_type_term=True, composite_room_types=True)
    x = context_inputs(enc, LabelLayout.of(tax), on)
    types, weights = room_type_mix(x)  # rooms in row order: the tie, the kitchen
    kitchen, office = 2, 6
    assert types[0].tolist()[:2] == [kitchen, office] and weights[0].tolist()[:2] == [0.5, 0.5]
    assert types[1].tolist()[0] == kitchen and weights[1].tolist() == [1.0, 0.0, 0.0, 0.0]
    torch.manual_seed(0)
    net = ContextNet(on).eval()
    with torch.no_grad():
        net.class_type.weight.normal_()
        emb = net.room_types.weight
        # the tie room's embedding is the mean of the kitchen's and the office's
        net.room_types.weight[office] = emb[kitchen]
    out = net(x).success.detach().numpy()  # [M, A]
    c1, c2 = (list(x.obj_rows).index(enc.node_ids.index(n)) for n in ("c1", "c2"))
    chair = int(x.obj_label[c1])
    cells = net.class_type.weight.detach().numpy()
    scale = net.success_scale.numpy()
    want = 0.5 * (cells[chair * 10 + office] - cells[chair * 10 + kitchen]) * scale
    # same counts, same (mean) embedding: the chairs differ by the cells' difference only
    assert np.allclose(out[c1] - out[c2], want, atol=1e-5)
    off = context_inputs(enc, LabelLayout.of(tax), ContextConfig(class_type_term=True))
    # without the option a composite reads as no type, as such networks were trained
    assert not (off.room_type_extra >= 0).any() and off.room_type.tolist() == [-1, kitchen]


def test_a_dropped_room_type_drops_the_whole_composite() -> None:
    tax = fx.taxonomy()
    enc = encode_graph(_tie_graph("bedroom or office"), tax, fx.raw_mapping(tax))
    x = context_inputs(enc, LabelLayout.of(tax), ContextConfig(composite_room_types=True))
    x.room_type = np.full_like(x.room_type, -1)  # room-type dropout hides the first type
    types, weights = room_type_mix(x)
    assert not weights.any() and (types == -1).all()


def _random_net(config: ContextConfig, seed: int) -> ContextNet:
    """Random weights, biases and non-trivial calibration maps."""
    torch.manual_seed(seed)
    net = ContextNet(config)
    with torch.no_grad():
        for p in net.parameters():
            p.uniform_(-0.6, 0.6)
        for name in ("success", "room"):
            getattr(net, f"{name}_scale").uniform_(0.5, 1.5)
            getattr(net, f"{name}_shift").uniform_(-0.5, 0.5)
    return net.eval()


def _per_object(net: ContextNet, x: ContextInputs) -> tuple[torch.Tensor, ...]:
    """The forward without the distinct-object shortcut: dropout masks of ones."""
    h = net.config.hidden
    rows = {"building": len(x.bldg_rows), "room1": len(x.room_rows), "room2": len(x.room_rows)}
    rows |= {"object1": len(x.obj_rows), "object2": len(x.obj_rows)}
    masks = {site: torch.ones(rows[site], h) for site in DROPOUT_SITES}
    out = net(x, masks)
    return out.distribution, out.success, out.room


@pytest.mark.parametrize(("nodes", "seed"), [(40, 0), (2_000, 2)])
@pytest.mark.parametrize(
    ("unknown", "class_type_term", "composite"),
    [("drop", False, False), ("input", False, False), ("drop", True, True)],
)
def test_running_each_distinct_object_once_changes_no_output(
    monkeypatch: pytest.MonkeyPatch,
    nodes: int,
    seed: int,
    unknown: str,
    class_type_term: bool,
    composite: bool,
) -> None:
    monkeypatch.setattr(context_module, "DISTINCT_MIN_OBJECTS", 0)  # small graphs too
    tax = load_taxonomy()
    graph = generate_building(SyntheticConfig.for_nodes(nodes, seed=seed), tax)
    enc = encode_graph(graph, tax, load_raw_mapping(taxonomy=tax))
    rng = np.random.default_rng(seed)
    is_room = enc.labels == tax.label_index()["room"]
    enc.room_label = np.where(is_room, rng.integers(-1, 10, enc.num_nodes), -1)
    if composite:  # about a third of the rooms get 1-3 further types (-1 pads the rest)
        extra = rng.integers(-1, 10, (enc.num_nodes, 3))
        extra[rng.random(enc.num_nodes) < 0.67] = -1
        enc.room_label_extra = np.where(is_room[:, None], extra, -1)
    cfg = ContextConfig(
        hidden=24, unknown=unknown, class_type_term=class_type_term, composite_room_types=composite
    )
    net = _random_net(cfg, seed)
    x = context_inputs(enc, LabelLayout.of(tax), cfg)
    first, _ = context_module.distinct_objects(x)
    assert len(first) < len(x.obj_rows)  # the shortcut has work to save
    with torch.no_grad():
        out = net(x)
        for got, ref in zip(
            (out.distribution, out.success, out.room), _per_object(net, x), strict=True
        ):
            assert torch.allclose(got, ref, atol=1e-5, rtol=0)


@pytest.mark.parametrize("class_type_term", [False, True])
def test_graphs_without_objects_rooms_or_buildings(class_type_term: bool) -> None:
    tax = load_taxonomy()
    net = _random_net(ContextConfig(hidden=8, class_type_term=class_type_term), 3)
    idx = tax.label_index()
    cases = [
        (np.array([idx["building"], idx["room"]]), np.array([[0], [1]])),  # no object
        (np.array([idx["chair"], idx["fabric"]]), np.zeros((2, 0))),  # no room, no building
        (np.zeros(0), np.zeros((2, 0))),  # nothing
    ]
    for labels, edges in cases:
        n = len(labels)
        enc = EncodedGraph(
            node_ids=[f"n{i}" for i in range(n)],
            labels=labels.astype(np.int64),
            edge_index=edges.astype(np.int64),
            category=np.array(
                [0 if lab == idx["chair"] else 1 if lab == idx["fabric"] else -1 for lab in labels],
                dtype=np.int64,
            ),
            room=np.full(n, -1, dtype=np.int64),
        )
        x = context_inputs(enc, LabelLayout.of(tax), net.config)
        with torch.no_grad():
            out = net(x)
        assert out.distribution.shape == out.success.shape == (len(x.obj_rows), 12)
        assert out.room.shape == (len(x.room_rows), 12) and torch.isfinite(out.room).all()
