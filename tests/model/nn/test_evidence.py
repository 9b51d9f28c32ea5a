"""Known outcomes as the v2 network's input: others' outcomes only (never an object's own), room and
building summaries, certain rooms, the distinct-object shortcut, and the predictor's named objects
and observations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import model.nn.context as context_module
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.config import ContextConfig
from model.nn.context import ContextNet, LabelLayout, context_inputs
from model.nn.estimates import ModelInfo
from model.nn.evidence import FEATURES_PER_OUTPUT, KnownOutcomes
from model.nn.observations import Observation, ObservationError
from model.nn.predictor import Predictor
from tests.model import tiny_scenes as fx

A = 12
CHAIR, FABRIC = slice(0, 3), slice(3, 6)


def _graph(chairs_a: int = 3, chairs_b: int = 2) -> SceneGraph:
    """Rooms a and b with chairs (c0..), a towel in b, and a chair in no room."""
    nodes = [Node("bld", Layer.BUILDING, "building")]
    nodes += [Node("a", Layer.ROOM, "room"), Node("b", Layer.ROOM, "room")]
    parent = {"a": "bld", "b": "bld"}
    for i in range(chairs_a + chairs_b):
        nodes.append(Node(f"c{i}", Layer.OBJECT, "chair"))
        parent[f"c{i}"] = "a" if i < chairs_a else "b"
    nodes += [Node("towel", Layer.OBJECT, "fabric"), Node("loose", Layer.OBJECT, "chair")]
    parent |= {"towel": "b", "loose": "bld"}
    return SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])


def _inputs(graph: SceneGraph, config: ContextConfig):  # type: ignore[no-untyped-def]
    tax = fx.taxonomy()
    enc = fx.encode(graph, tax, fx.raw_mapping(tax), "s")
    return enc, context_inputs(enc, LabelLayout.of(tax), config)


def _net(seed: int = 0) -> ContextNet:
    torch.manual_seed(seed)
    net = ContextNet(ContextConfig(hidden=16, evidence=True, class_type_term=True))
    with torch.no_grad():  # the evidence layers start at zero: give them weight
        for layer in (net.success_evidence, net.room_evidence):
            layer.weight.normal_(0.0, 0.5)
    return net.eval()


def _outcomes(x, known: dict[int, list[bool]]) -> KnownOutcomes:  # type: ignore[no-untyped-def]
    """Objects (by output position) whose chair outcomes are known: [dragged, carried, stepped]."""
    out = KnownOutcomes.none(len(x.obj_rows), A)
    for m, values in known.items():
        out.known[m, CHAIR] = True
        out.afforded[m, CHAIR] = values
    return out


def _pos(enc, x, nid: str) -> int:  # type: ignore[no-untyped-def]
    return int(np.flatnonzero(x.obj_rows == enc.node_ids.index(nid))[0])


def test_an_object_reads_the_others_outcomes_in_its_room_and_building_never_its_own() -> None:
    enc, x = _inputs(_graph(), ContextConfig(evidence=True))
    c0, c1, c3, towel = (_pos(enc, x, n) for n in ("c0", "c1", "c3", "towel"))
    y = x.with_outcomes(_outcomes(x, {c0: [True, False, False]}), (3, 3, 3, 3))
    assert y.obj_evidence is not None and y.room_evidence is not None
    assert y.obj_evidence.shape == (len(x.obj_rows), FEATURES_PER_OUTPUT * A)
    room_k, room_p, room_rate = (y.obj_evidence[:, i * A : (i + 1) * A] for i in range(3))
    bld_k = y.obj_evidence[:, 3 * A : 4 * A]
    assert not y.obj_evidence[c0].any()  # c0's own outcome is not its own input
    assert np.expm1(room_k[c1, CHAIR]).tolist() == pytest.approx([1, 1, 1])  # c0, same room
    assert np.expm1(room_p[c1, CHAIR]).tolist() == pytest.approx([1, 0, 0])
    assert room_rate[c1, 0] > 0 > room_rate[c1, 1]  # one yes for dragged, one no for carried
    assert not room_k[c3].any()  # another room ...
    assert np.expm1(bld_k[c3, CHAIR]).tolist() == pytest.approx([1, 1, 1])  # ... same building
    assert not y.obj_evidence[towel].any()  # another category reads nothing of chairs
    room_a = int(np.flatnonzero(y.room_rows == enc.node_ids.index("a"))[0])
    assert np.expm1(y.room_evidence[room_a, CHAIR]).tolist() == pytest.approx([1, 1, 1])
    assert not y.room_evidence[room_a, FABRIC].any()


def test_own_outcome_leaves_the_objects_estimate_and_moves_its_neighbours() -> None:
    net = _net()
    enc, x = _inputs(_graph(), net.config)
    c0, c1 = _pos(enc, x, "c0"), _pos(enc, x, "c1")
    sizes = net.config.category_sizes
    with torch.no_grad():
        plain = net(x.with_outcomes(_outcomes(x, {}), sizes)).success
        shown = net(x.with_outcomes(_outcomes(x, {c0: [True, False, True]}), sizes)).success
        none = net(x).success
    assert torch.allclose(plain, none)  # nothing known reads as a network without evidence
    assert torch.allclose(shown[c0], plain[c0])
    assert not torch.allclose(shown[c1], plain[c1])


def test_a_known_afforder_makes_its_room_certain_and_a_known_negative_adds_nothing() -> None:
    net = _net(1)
    with torch.no_grad():  # rooms read no summaries here: only their objects' hazards differ
        net.room_evidence.weight.zero_()
    enc, x = _inputs(_graph(chairs_a=1, chairs_b=1), net.config)
    sizes = net.config.category_sizes
    c0 = _pos(enc, x, "c0")
    room_a = int(np.flatnonzero(x.room_rows == enc.node_ids.index("a"))[0])

    def room(known: dict[int, list[bool]]) -> torch.Tensor:
        with torch.no_grad():
            out = net(x.with_outcomes(_outcomes(x, known), sizes)).room
        return torch.sigmoid(out)[room_a, CHAIR]

    yes, unknown, no = room({c0: [True] * 3}), room({}), room({c0: [False] * 3})
    assert (yes > 1 - 1e-6).all()
    assert (no < unknown).all() and (unknown < yes).all()  # the unknown chair adds some hazard


def test_distinct_shortcut_keeps_known_outcomes_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    net = _net(2)
    _, x = _inputs(_graph(chairs_a=6, chairs_b=5), net.config)
    known = {m: [bool(m % 2), bool(m % 3), False] for m in range(0, len(x.obj_rows), 2)}
    y = x.with_outcomes(_outcomes(x, known), net.config.category_sizes)
    with torch.no_grad():
        monkeypatch.setattr(context_module, "DISTINCT_MIN_OBJECTS", 10**9)
        per_object = net(y)
        monkeypatch.setattr(context_module, "DISTINCT_MIN_OBJECTS", 1)
        shortcut = net(y)
    for name in ("distribution", "success", "room"):
        assert torch.allclose(getattr(per_object, name), getattr(shortcut, name), atol=1e-6)


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    tax = fx.taxonomy()
    return Predictor(_net(3), tax, fx.raw_mapping(tax), ModelInfo("test", "0", "0" * 64))


def test_observations_fix_their_objects_and_move_the_others(predictor: Predictor) -> None:
    g = _graph()
    before = predictor.predict(g)
    seen = [Observation("c0", {"dragged": True, "carried": False})]
    after = predictor.predict(g, observations=seen)
    assert after.success["c0"]["dragged"] == 1.0 and after.success["c0"]["carried"] == 0.0
    assert after.success["c0"]["stepped"] == pytest.approx(before.success["c0"]["stepped"])
    assert after.sources["c0"] == "observed"
    assert after.success["c1"] != pytest.approx(before.success["c1"])  # its room-mate moved
    assert after.rooms["a"]["chair"]["dragged"] == 1.0  # the room surely holds a dragged chair
    # room b's chairs read the building's summary
    assert after.rooms["b"]["chair"] != pytest.approx(before.rooms["b"]["chair"])


def test_named_objects_inform_the_others_with_use_labels(predictor: Predictor) -> None:
    g = _graph()
    named = SceneGraph(
        [
            n if n.id != "c0" else Node("c0", Layer.OBJECT, "chair", raw_label="office chair")
            for n in g.nodes
        ],
        list(g.edges),
    )
    plain = predictor.predict(named, use_labels=False)
    labelled = predictor.predict(named, use_labels=True)
    assert plain.success["c1"] == pytest.approx(predictor.predict(g).success["c1"])
    assert labelled.success["c1"] != pytest.approx(plain.success["c1"])
    # c0's own estimate: its label pooled with a context that never saw its own name
    assert labelled.sources["c0"] == "label"


@pytest.mark.parametrize(
    ("observation", "loc", "words"),
    [
        (Observation("ghost", {"dragged": True}), ("observations", 0, "node"), "not in the graph"),
        (Observation("a", {"dragged": True}), ("observations", 0, "node"), "room layer"),
        (
            Observation("c0", {"wet_surface": True}),
            ("observations", 0, "affords", "wet_surface"),
            "not an affordance of category 'chair'",
        ),
    ],
)
def test_bad_observations_are_one_error_naming_the_item(
    predictor: Predictor, observation: Observation, loc: tuple[object, ...], words: str
) -> None:
    with pytest.raises(ObservationError) as info:
        predictor.predict(_graph(), observations=[observation])
    (problem,) = info.value.problems
    assert problem.loc == loc and words in problem.msg


def test_contradicting_observations_name_both_items(predictor: Predictor) -> None:
    seen = [Observation("c0", {"dragged": True}), Observation("c0", {"dragged": False})]
    with pytest.raises(ObservationError) as info:
        predictor.predict(_graph(), observations=seen)
    (problem,) = info.value.problems
    assert problem.loc == ("observations", 1, "affords", "dragged")
    assert "observations[0]" in problem.msg
