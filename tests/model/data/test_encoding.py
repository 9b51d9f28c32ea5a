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


@pytest.fixture(scope="module")
def tax() -> Taxonomy:
    return fx.taxonomy()


@pytest.fixture(scope="module")
def mapping(tax: Taxonomy) -> RawMapping:
    return fx.raw_mapping(tax)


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


def test_rows_skip_places_and_keep_input_order(tax: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(_graph(), tax, mapping)
    assert enc.node_ids == ["b", "r", "c1", "c2", "c3", "g1", "g2", "w", "loose"]
    idx = tax.label_index()
    assert enc.labels.dtype == np.int64
    assert enc.labels.tolist() == [
        idx["building"], idx["room"], idx["chair"], idx["chair"], idx["chair"],
        idx["unknown"], idx["unknown"], idx["unknown"], idx["desk"],
    ]  # fmt: skip


def test_edges_link_objects_to_their_room_through_places_else_the_building(
    tax: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), tax, mapping)
    row = {n: i for i, n in enumerate(enc.node_ids)}
    pairs = {(enc.node_ids[s], enc.node_ids[d]) for s, d in enc.edge_index.T.tolist()}
    assert enc.edge_index.dtype == np.int64 and enc.edge_index.shape == (2, 8)
    assert pairs == {("b", "r"), ("b", "loose")} | {
        ("r", o) for o in ("c1", "c2", "c3", "g1", "g2", "w")
    }
    assert enc.room[row["c1"]] == row["r"] and enc.room[row["g2"]] == row["r"]
    assert enc.room[row["loose"]] == -1 and enc.room[row["r"]] == -1


def test_each_unknown_node_warns_once_even_when_labels_repeat(
    tax: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), tax, mapping)
    assert enc.warnings == [
        "node 'g1': label 'flux capacitor' is unknown; it is used as an 'unknown' input node",
        "node 'g2': label 'flux capacitor' is unknown; it is used as an 'unknown' input node",
        "node 'w': label 'wall' maps to no object class; it is used as an 'unknown' input node",
    ]


def test_categories_and_targets_follow_each_nodes_raw_label(
    tax: Taxonomy, mapping: RawMapping
) -> None:
    enc = encode_graph(_graph(), tax, mapping, with_targets=True)
    chair = list(tax.categories).index("chair")
    assert enc.category.tolist() == [-1, -1, chair, chair, chair, -1, -1, -1, -1]
    assert enc.target is not None and enc.has_target is not None
    assert enc.has_target.tolist() == [False, False, True, True, True, False, False, False, False]
    affs = tax.categories["chair"].affordances
    s = tax.output_slices["chair"]
    expect = {"c1": "dragged", "c2": "carried", "c3": "dragged"}
    for i, nid in enumerate(enc.node_ids):
        if nid in expect:
            vec = enc.target[i, s].tolist()
            assert vec == [1.0 if a == expect[nid] else 0.0 for a in affs], nid
            assert enc.target[i].sum() == 1.0


def test_without_targets_arrays_are_none(tax: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(_graph(), tax, mapping)
    assert enc.target is None and enc.has_target is None


def test_graph_of_one_building_has_no_edges(tax: Taxonomy, mapping: RawMapping) -> None:
    enc = encode_graph(SceneGraph([Node("b", Layer.BUILDING, "building")]), tax, mapping)
    assert enc.num_nodes == 1 and enc.edge_index.shape == (2, 0)
    assert enc.room.tolist() == [-1] and enc.category.tolist() == [-1]
