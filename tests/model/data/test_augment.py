"""Augmentation on encoded graphs: how many rows go, which rows, re-indexing and seeding."""

from __future__ import annotations

import numpy as np
import pytest

from model.data.augment import (
    HEAVY_MODES,
    AugmentError,
    augment_graph,
    augmentation_rng,
    delete_random_objects,
    delete_room_categories,
    delete_rooms,
    deletion_count,
    drop_rows,
    heavy_augment_graph,
    object_rows,
)
from model.data.encoding import EncodedGraph, encode_graph
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy

MAPPING_TSV = """raw_name\tclass\taffordances\tnote
office chair\tchair\tdragged\t
mug\tcontainer_liquids\thot_liquids\t
towel\tfabric\twet_surface\t
"""


def building(rooms: int, objects_per_room: int) -> SceneGraph:
    """building → rooms → objects, cycling through a labelled and an unlabelled raw name."""
    raws = ["office chair", "mug", "towel", "table"]
    nodes = [Node("building", Layer.BUILDING, "building")]
    edges = []
    for r in range(rooms):
        nodes.append(Node(f"room_{r}", Layer.ROOM, "room"))
        edges.append(Edge("building", f"room_{r}"))
        for j in range(objects_per_room):
            raw = raws[(r + j) % len(raws)]
            label = {"office chair": "chair", "mug": "container_liquids", "towel": "fabric"}
            oid = f"obj_{r}_{j}"
            nodes.append(Node(oid, Layer.OBJECT, label.get(raw, raw), raw_label=raw))
            edges.append(Edge(f"room_{r}", oid))
    return SceneGraph(nodes, edges)


def encoded(
    taxonomy: Taxonomy, mapping: RawMapping, rooms: int, per_room: int, scene: str = "s"
) -> EncodedGraph:
    enc = encode_graph(building(rooms, per_room), taxonomy, mapping, with_targets=True)
    enc.scene_id = scene
    enc.room_type = ["Kitchen" if i.startswith("room_") else "" for i in enc.node_ids]
    return enc


@pytest.mark.parametrize(
    ("nodes", "objects", "fraction", "expected"),
    [
        (10, 7, 0.2, 2),  # 2.0
        (8, 5, 0.2, 2),  # 1.6 rounds up
        (7, 4, 0.2, 1),  # 1.4 rounds down
        (3, 1, 0.2, 1),  # 0.6 rounds up
        (2, 0, 0.2, 0),  # no objects: nothing to delete
        (20, 2, 0.2, 2),  # 4 wanted, only 2 objects: all objects go
        (10, 7, 0.0, 0),
        (10, 7, 1.0, 7),
    ],
)
def test_deletion_count_rounds_and_caps_at_objects(
    nodes: int, objects: int, fraction: float, expected: int
) -> None:
    assert deletion_count(nodes, objects, fraction) == expected


@pytest.mark.parametrize(("nodes", "objects", "fraction"), [(5, 3, -0.1), (5, 3, 1.5), (3, 5, 0.2)])
def test_deletion_count_rejects_out_of_range(nodes: int, objects: int, fraction: float) -> None:
    with pytest.raises(AugmentError):
        deletion_count(nodes, objects, fraction)


@pytest.mark.parametrize(("rooms", "per_room"), [(1, 3), (2, 4), (3, 3), (1, 8)])
def test_deletes_round_fifth_of_nodes_and_only_objects(
    taxonomy: Taxonomy, mapping: RawMapping, rooms: int, per_room: int
) -> None:
    g = encoded(taxonomy, mapping, rooms, per_room)
    n = g.num_nodes
    aug = delete_random_objects(g, taxonomy, 0.2, np.random.default_rng(0))
    deleted = set(g.node_ids) - set(aug.node_ids)
    assert len(deleted) == min(round(0.2 * n), rooms * per_room)
    assert all(i.startswith("obj_") for i in deleted)
    assert {"building", *(f"room_{r}" for r in range(rooms))} <= set(aug.node_ids)


def test_too_few_objects_deletes_all_objects_and_keeps_structure(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=6, per_room=1)
    g_sparse = drop_rows(g, object_rows(g, taxonomy)[:4])  # 9 nodes, 2 of them objects
    # round(0.3 · 9) = 3 deletions wanted, only 2 objects exist: both go, nothing else does
    aug = delete_random_objects(g_sparse, taxonomy, 0.3, np.random.default_rng(1))
    assert object_rows(aug, taxonomy).size == 0
    assert aug.num_nodes == 7  # building and six rooms


def test_drop_rows_reindexes_edges_room_targets_and_metadata(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=2, per_room=3, scene="scene-x")
    drop = [g.node_ids.index("obj_0_1"), g.node_ids.index("obj_1_0")]
    aug = drop_rows(g, np.asarray(drop))
    old = {nid: i for i, nid in enumerate(g.node_ids)}
    assert aug.scene_id == "scene-x"
    assert aug.room_type is not None and g.room_type is not None
    assert aug.target is not None and g.target is not None
    assert aug.has_target is not None and g.has_target is not None
    for i, nid in enumerate(aug.node_ids):
        j = old[nid]
        assert aug.labels[i] == g.labels[j]
        assert aug.category[i] == g.category[j]
        assert np.array_equal(aug.target[i], g.target[j])
        assert aug.has_target[i] == g.has_target[j]
        assert aug.room_type[i] == g.room_type[j]
        expected_room = g.node_ids[g.room[j]] if g.room[j] >= 0 else None
        assert (aug.node_ids[aug.room[i]] if aug.room[i] >= 0 else None) == expected_room
    kept_edges = {
        (g.node_ids[s], g.node_ids[t])
        for s, t in g.edge_index.T
        if g.node_ids[t] not in {"obj_0_1", "obj_1_0"}
    }
    assert {(aug.node_ids[s], aug.node_ids[t]) for s, t in aug.edge_index.T} == kept_edges
    assert aug.edge_index.dtype == np.int64 and aug.room.dtype == np.int64


def test_drop_rows_rejects_rows_out_of_range(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    g = encoded(taxonomy, mapping, rooms=1, per_room=2)
    with pytest.raises(AugmentError, match="within"):
        drop_rows(g, np.asarray([g.num_nodes]))


def test_same_seed_gives_same_arrays(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    g = encoded(taxonomy, mapping, rooms=3, per_room=6)
    a = augment_graph(g, taxonomy, count=4, fraction=0.2, seed=7)
    b = augment_graph(g, taxonomy, count=4, fraction=0.2, seed=7)
    assert [x.node_ids for x in a] == [y.node_ids for y in b]
    assert all(np.array_equal(x.edge_index, y.edge_index) for x, y in zip(a, b, strict=True))


def test_different_seed_scene_or_copy_index_gives_different_deletions(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=3, per_room=8, scene="a")
    h = encoded(taxonomy, mapping, rooms=3, per_room=8, scene="b")
    copies = augment_graph(g, taxonomy, count=4, fraction=0.2, seed=0)
    other_seed = augment_graph(g, taxonomy, count=4, fraction=0.2, seed=1)
    other_scene = augment_graph(h, taxonomy, count=4, fraction=0.2, seed=0)
    ids = [tuple(c.node_ids) for c in copies]
    assert len(set(ids)) > 1  # copies of one graph differ from one another
    assert ids != [tuple(c.node_ids) for c in other_seed]
    assert ids != [tuple(c.node_ids) for c in other_scene]


def test_augmentation_rng_rejects_negative_seed() -> None:
    with pytest.raises(AugmentError, match="non-negative"):
        augmentation_rng(-1, "scene", 0)


def test_input_side_carries_no_ground_truth(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    """The copy's labels are class indices only; ground truth stays in target/has_target."""
    g = encoded(taxonomy, mapping, rooms=2, per_room=5)
    aug = augment_graph(g, taxonomy, count=1, fraction=0.2, seed=0)[0]
    stripped = encode_graph(building(2, 5), taxonomy, mapping, with_targets=False)
    keep = [stripped.node_ids.index(i) for i in aug.node_ids]
    assert np.array_equal(aug.labels, stripped.labels[keep])
    assert aug.has_target is not None and aug.has_target.any()


# ------------------------------------------------------------------ heavier deletion
def _objects_by_room(g: EncodedGraph, taxonomy: Taxonomy) -> dict[str, list[str]]:
    rows = object_rows(g, taxonomy)
    out: dict[str, list[str]] = {}
    for i in rows.tolist():
        out.setdefault(g.node_ids[int(g.room[i])], []).append(g.node_ids[i])
    return out


def test_room_deletion_empties_whole_rooms_and_keeps_every_room(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=8, per_room=3)
    before = _objects_by_room(g, taxonomy)
    out = delete_rooms(g, taxonomy, 0.5, np.random.default_rng(3))
    after = _objects_by_room(out, taxonomy)
    assert [n for n in out.node_ids if n.startswith("room_")] == [f"room_{r}" for r in range(8)]
    assert 0 < len(after) < len(before)
    assert all(after[r] == before[r] for r in after)  # a room keeps all its objects or none
    assert out.room_target is not None and g.room_target is not None
    keep = [g.node_ids.index(n) for n in out.node_ids]
    assert np.array_equal(out.room_target, g.room_target[keep])  # truth of the full graph


def test_room_category_deletion_removes_a_category_from_a_room_entirely(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=6, per_room=8)
    out = delete_room_categories(g, taxonomy, 0.5, np.random.default_rng(1))
    assert 0 < out.num_nodes < g.num_nodes

    def count(e: EncodedGraph, r: int, c: int) -> int:
        room_row = e.node_ids.index(f"room_{r}")
        return int(((e.room == room_row) & (e.category == c)).sum())

    for r in range(6):
        for c in range(len(taxonomy.categories)):
            assert count(out, r, c) in (0, count(g, r, c))
    tables = [i for i, n in enumerate(g.node_ids) if n.startswith("obj_") and g.category[i] < 0]
    assert all(g.node_ids[i] in out.node_ids for i in tables)  # no category: never deleted


def test_half_deletion_and_the_heavy_cycle_are_seeded(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    g = encoded(taxonomy, mapping, rooms=4, per_room=5)
    half = delete_random_objects(g, taxonomy, 0.5, np.random.default_rng(0), of_objects=True)
    assert g.num_nodes - half.num_nodes == 10
    a = heavy_augment_graph(g, taxonomy, 6, seed=2)
    b = heavy_augment_graph(g, taxonomy, 6, seed=2)
    assert len(a) == 6 and len(HEAVY_MODES) == 3
    assert [x.node_ids for x in a] == [x.node_ids for x in b]
    assert a[0].num_nodes == half.num_nodes  # copy 0 is the "half" mode
    with pytest.raises(AugmentError):
        delete_rooms(g, taxonomy, 1.5, np.random.default_rng(0))
