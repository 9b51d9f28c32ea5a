"""encode_graph: rows, labels, categories, contains edges to the nearest room (or building),
per-node warnings and targets, with label resolution shared between nodes of one call."""

from __future__ import annotations

import numpy as np
import pytest

from model.data.encoding import encode_graph
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy
from tests.model import tiny_scenes as fx

MAPPING_TSV = fx.RAW_TSV  # the `mapping` fixture (tests/model/data/conftest.py) parses it


def _graph() -> SceneGraph:
    nodes = [
        Node("b", Layer.BUILDING, "building"),
        Node("r", Layer.ROOM, "room"),
        Node("p", Layer.PLACE, "place"),
        Node("c1", Layer.OBJECT, "chair", raw_label="office chair"),
        Node("c2", Layer.OBJECT, "chair", raw_label="kitchen chair"),
        Node("c3", Layer.OBJECT, "chair", raw_label="office chair"),
        Node("g1", Layer.OBJECT, "flux capacitor"),
        Node("g2", Layer.OBJECT, "flux capacitor"),
        Node("w", Layer.OBJECT, "wall"),
        Node("loose", Layer.OBJECT, "desk"),
    ]
    parent = {"r": "b", "p": "r", "c1": "p", "c2": "r", "c3": "r", "g1": "r", "g2": "p"}
    parent |= {"w": "r", "loose": "b"}
    return SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()])


def test_rows_skip_places_and_keep_input_order(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(_graph(), taxonomy, mapping)
    assert enc.node_ids == ["b", "r", "c1", "c2", "c3", "g1", "g2", "w", "loose"]
    idx = taxonomy.label_index()
    assert enc.labels.dtype == np.int64
    assert enc.labels.tolist() == [
        idx["building"], idx["room"], idx["chair"], idx["chair"], idx["chair"],
        idx["unknown"], idx["unknown"], idx["unknown"], idx["desk"],
    ]  # fmt: skip


def test_edges_link_objects_to_their_room_through_places_else_the_building(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), taxonomy, mapping)
    row = {n: i for i, n in enumerate(enc.node_ids)}
    pairs = {(enc.node_ids[s], enc.node_ids[d]) for s, d in enc.edge_index.T.tolist()}
    assert enc.edge_index.dtype == np.int64 and enc.edge_index.shape == (2, 8)
    assert pairs == {("b", "r"), ("b", "loose")} | {
        ("r", o) for o in ("c1", "c2", "c3", "g1", "g2", "w")
    }
    assert enc.room[row["c1"]] == row["r"] and enc.room[row["g2"]] == row["r"]
    assert enc.room[row["loose"]] == -1 and enc.room[row["r"]] == -1


def test_each_unknown_node_warns_once_even_when_labels_repeat(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), taxonomy, mapping)
    assert enc.warnings == [
        "node 'g1': label 'flux capacitor' is unknown; it is used as an 'unknown' input node",
        "node 'g2': label 'flux capacitor' is unknown; it is used as an 'unknown' input node",
        "node 'w': label 'wall' maps to no object class; it is used as an 'unknown' input node",
    ]


def test_categories_and_targets_follow_each_nodes_raw_label(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), taxonomy, mapping, with_targets=True)
    chair = list(taxonomy.categories).index("chair")
    assert enc.category.tolist() == [-1, -1, chair, chair, chair, -1, -1, -1, -1]
    assert enc.target is not None and enc.has_target is not None
    assert enc.has_target.tolist() == [False, False, True, True, True, False, False, False, False]
    affs = taxonomy.categories["chair"].affordances
    s = taxonomy.output_slices["chair"]
    expect = {"c1": "dragged", "c2": "carried", "c3": "dragged"}
    for i, nid in enumerate(enc.node_ids):
        if nid in expect:
            vec = enc.target[i, s].tolist()
            assert vec == [1.0 if a == expect[nid] else 0.0 for a in affs], nid
            assert enc.target[i].sum() == 1.0


def test_without_targets_arrays_are_none(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(_graph(), taxonomy, mapping)
    assert enc.target is None and enc.has_target is None


def test_graph_of_one_building_has_no_edges(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(SceneGraph([Node("b", Layer.BUILDING, "building")]), taxonomy, mapping)
    assert enc.num_nodes == 1 and enc.edge_index.shape == (2, 0)
    assert enc.room.tolist() == [-1] and enc.category.tolist() == [-1]


def _random_graph(seed: int) -> SceneGraph:
    """Buildings, rooms (some without a building), places, objects under any of them or none."""
    rng = np.random.default_rng(seed)
    names = ["chair", "desk", "flux capacitor", "wall", "office chair", "room", "building"]
    nodes: list[Node] = []
    edges: list[Edge] = []
    by_layer: dict[Layer, list[str]] = {layer: [] for layer in Layer}
    order = [Layer.BUILDING] * 2 + [Layer.ROOM] * 6 + [Layer.PLACE] * 5 + [Layer.OBJECT] * 40
    rng.shuffle(order[1:])  # the first node stays a building; the rest come in any order
    for i, layer in enumerate(order):
        nid = f"{layer.value}{i}"
        raw = names[int(rng.integers(len(names)))] if rng.random() < 0.5 else None
        nodes.append(Node(nid, layer, names[int(rng.integers(len(names)))], raw_label=raw))
        by_layer[layer].append(nid)
    allowed = {
        Layer.ROOM: [Layer.BUILDING],
        Layer.PLACE: [Layer.BUILDING, Layer.ROOM],
        Layer.OBJECT: [Layer.BUILDING, Layer.ROOM, Layer.PLACE],
    }
    for node in nodes:
        options = [p for layer in allowed.get(node.layer, []) for p in by_layer[layer]]
        if options and rng.random() < 0.85:
            edges.append(Edge(options[int(rng.integers(len(options)))], node.id))
    return SceneGraph(nodes, edges)


@pytest.mark.parametrize("seed", range(12))
def test_structure_equals_nearest_room_else_building_on_random_graphs(
    taxonomy: Taxonomy, mapping: RawMapping, seed: int
) -> None:
    graph = _random_graph(seed)
    enc = encode_graph(graph, taxonomy, mapping)
    row = {nid: i for i, nid in enumerate(enc.node_ids)}
    expected_edges: list[tuple[int, int]] = []
    expected_room = [-1] * enc.num_nodes
    for node in graph.nodes:
        if node.layer in (Layer.PLACE, Layer.BUILDING):
            continue
        room = graph.ancestor(node.id, Layer.ROOM) if node.layer is Layer.OBJECT else None
        if room is not None:
            expected_room[row[node.id]] = row[room]
        up = room or graph.ancestor(node.id, Layer.BUILDING)
        if up is not None:
            expected_edges.append((row[up], row[node.id]))
    assert enc.edge_index.T.tolist() == [list(e) for e in expected_edges]
    assert enc.room.tolist() == expected_room
    idx = taxonomy.label_index()
    for node in graph.nodes:
        if node.layer in (Layer.BUILDING, Layer.ROOM):
            assert enc.labels[row[node.id]] == idx[node.layer.value]
            assert enc.category[row[node.id]] == -1


# ------------------------------------------------------ room types and room-level truth
def test_room_labels_naming_a_type_become_room_label(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    nodes = [Node("b", Layer.BUILDING, "building")]
    nodes += [Node(r, Layer.ROOM, lab) for r, lab in [("r1", "Kitchen"), ("r2", "room")]]
    nodes += [Node("r3", Layer.ROOM, "Hall/stairwell"), Node("r4", Layer.ROOM, "spa")]
    nodes.append(Node("c", Layer.OBJECT, "chair"))
    edges = [Edge("b", r) for r in ("r1", "r2", "r3", "r4")] + [Edge("r1", "c")]
    enc = encode_graph(SceneGraph(nodes, edges), taxonomy, mapping)
    assert enc.room_label is not None
    # bedroom 0, bathroom 1, kitchen 2, ..., hallway 5 (model/taxonomy/room_types.toml)
    assert enc.room_label.tolist() == [-1, 2, -1, 5, -1, -1]
    idx = taxonomy.label_index()
    assert enc.labels[1:5].tolist() == [idx["room"]] * 4  # the type is a separate input
    assert enc.room_label_extra is None  # no composite label


def test_composite_room_labels_give_their_first_type_and_the_others(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    nodes = [Node("b", Layer.BUILDING, "building")]
    labels = [("r1", "Tie: Bedroom & Office"), ("r2", "kitchen"), ("r3", "kitchen & closet")]
    nodes += [Node(r, Layer.ROOM, lab) for r, lab in labels]
    nodes.append(Node("r4", Layer.ROOM, "Tie: Laundry room & Bedroom & Kitchen"))
    enc = encode_graph(
        SceneGraph(nodes, [Edge("b", r) for r, _ in [*labels, ("r4", "")]]), taxonomy, mapping
    )
    assert enc.room_label is not None and enc.room_label_extra is not None
    assert enc.room_label.tolist() == [-1, 0, 2, -1, 7]
    assert enc.room_label_extra.tolist() == [
        [-1, -1, -1],
        [6, -1, -1],  # bedroom & office
        [-1, -1, -1],
        [-1, -1, -1],  # a part that names no type: no type
        [0, 2, -1],  # laundry room & bedroom & kitchen
    ]


def test_room_truth_is_any_labelled_object_of_the_room_affording_it(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    nodes = [Node("b", Layer.BUILDING, "building")]
    nodes += [Node("r1", Layer.ROOM, "room"), Node("r2", Layer.ROOM, "room")]
    nodes += [
        Node("s", Layer.OBJECT, "chair", raw_label="step stool"),  # stepped + carried
        Node("o", Layer.OBJECT, "chair", raw_label="office chair"),  # dragged
        Node("p", Layer.OBJECT, "chair"),  # no sub-category: no truth; r2's chair 0s unknown
        Node("t", Layer.OBJECT, "fabric", raw_label="bath towel"),
        Node("q", Layer.OBJECT, "chair"),  # unannotated too, beside r1's positives
        Node("m", Layer.OBJECT, "fabric"),  # unannotated fabric beside r2's towel (a positive)
    ]
    parent = {
        "r1": "b",
        "r2": "b",
        "s": "r1",
        "o": "r1",
        "p": "r2",
        "t": "r2",
        "q": "r1",
        "m": "r2",
    }
    enc = encode_graph(
        SceneGraph(nodes, [Edge(p, c) for c, p in parent.items()]),
        taxonomy,
        mapping,
        with_targets=True,
    )
    assert enc.room_target is not None and enc.has_room_target is not None
    chair, fabric = taxonomy.output_slices["chair"], taxonomy.output_slices["fabric"]
    known = enc.has_room_target
    assert known.shape == enc.room_target.shape
    assert not known[[0, 3, 4, 5, 6, 7, 8]].any()  # only room rows carry room truth
    assert enc.room_target[1, chair].tolist() == [1.0, 1.0, 1.0]
    assert known[1, chair].all()  # positives stay known beside the unannotated chair q
    assert enc.room_target[2, chair].tolist() == [0.0, 0.0, 0.0]
    # r2 holds chair p with no annotated sub-category: its chair 0s are not negatives
    assert not known[2, chair].any()
    assert enc.room_target[2, fabric].tolist() == [0.0, 0.0, 1.0]
    # the pair (r2, fabric) has a positive: kept whole, unannotated fabric m beside it
    assert known[2, fabric].all() and known[1, fabric].all()
    assert not enc.room_target[[0, 3, 4, 5, 6, 7, 8]].any()
