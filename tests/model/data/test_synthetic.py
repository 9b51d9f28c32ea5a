"""Synthetic building generator: sizes, layers, positions, adjacency, themes and seeding."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import pytest

from model.data.synthetic import (
    SyntheticConfig,
    SyntheticError,
    generate_building,
    load_themes,
    parse_themes,
)
from model.graph.scene_graph import Layer, Relation, SceneGraph
from model.taxonomy.taxonomy import load_taxonomy


def room_graph(g: SceneGraph) -> nx.Graph:
    rooms = nx.Graph()
    rooms.add_nodes_from(n.id for n in g.nodes_in(Layer.ROOM))
    rooms.add_edges_from(
        (e.source, e.target) for e in g.adjacent_edges() if g.node(e.source).layer is Layer.ROOM
    )
    return rooms


@pytest.mark.parametrize(
    ("rooms", "per_room", "places"), [(1, 0, False), (3, 2, False), (7, 5, True), (0, 4, False)]
)
def test_node_counts_per_layer(rooms: int, per_room: int, places: bool) -> None:
    config = SyntheticConfig(rooms=rooms, objects_per_room=per_room, seed=0, places=places)
    g = generate_building(config)
    assert len(g) == config.num_nodes
    assert len(g.nodes_in(Layer.BUILDING)) == 1
    assert len(g.nodes_in(Layer.ROOM)) == rooms
    assert len(g.nodes_in(Layer.OBJECT)) == rooms * per_room
    assert len(g.nodes_in(Layer.PLACE)) == (rooms * config.places_per_room if places else 0)
    assert all(len(objs) == per_room for room, objs in g.objects_by_room().items() if room)
    assert not g.warnings  # every object has a room


@pytest.mark.parametrize("rooms", [2, 5, 10, 17])
@pytest.mark.parametrize("door_p", [0.0, 0.5, 1.0])
def test_rooms_are_connected_through_grid_neighbours(rooms: int, door_p: float) -> None:
    config = SyntheticConfig(rooms, 1, seed=rooms, extra_door_probability=door_p)
    g = generate_building(config)
    rg = room_graph(g)
    assert nx.is_connected(rg)
    for a, b in rg.edges:
        pa, pb = g.node(a).position, g.node(b).position
        assert pa is not None and pb is not None
        # grid neighbours: one cell apart along exactly one axis
        steps = sorted(abs(pa[i] - pb[i]) / config.room_size for i in (0, 1))
        assert steps == pytest.approx([0.0, 1.0])
    if door_p == 0.0:
        assert rg.number_of_edges() == rooms - 1  # a spanning tree, nothing more


def test_without_adjacency_or_positions() -> None:
    g = generate_building(SyntheticConfig(4, 3, seed=0, adjacency=False, positions=False))
    assert not g.adjacent_edges()
    assert all(n.position is None for n in g.nodes)


def test_objects_lie_inside_their_room_cell() -> None:
    config = SyntheticConfig(9, 6, seed=3)
    g = generate_building(config)
    half = config.room_size / 2
    for room, objs in g.objects_by_room().items():
        assert room is not None
        centre = g.node(room).position
        assert centre is not None
        for oid in objs:
            pos = g.node(oid).position
            assert pos is not None
            assert abs(pos[0] - centre[0]) < half and abs(pos[1] - centre[1]) < half
            assert 0.0 <= pos[2] <= 2.0


def test_place_layer_links_rooms_places_and_objects() -> None:
    g = generate_building(SyntheticConfig(4, 5, seed=1, places=True, places_per_room=3))
    for obj in g.nodes_in(Layer.OBJECT):
        parent = g.parent(obj.id)
        assert parent is not None and g.node(parent).layer is Layer.PLACE
    places = nx.Graph()
    places.add_nodes_from(n.id for n in g.nodes_in(Layer.PLACE))
    places.add_edges_from(
        (e.source, e.target)
        for e in g.edges
        if e.relation is Relation.ADJACENT and g.node(e.source).layer is Layer.PLACE
    )
    assert nx.is_connected(places)


def test_labels_are_taxonomy_classes_and_follow_themes() -> None:
    tax = load_taxonomy()
    themes = {t.name: set(t.classes) for t in load_themes()}
    g = generate_building(SyntheticConfig(30, 20, seed=2, stray_fraction=0.0))
    for room, objs in g.objects_by_room().items():
        assert room is not None
        theme = themes[g.node(room).metadata["theme"]]
        assert {g.node(o).label for o in objs} <= theme
    assert {n.label for n in g.nodes_in(Layer.OBJECT)} <= set(tax.classes)


def test_same_seed_same_graph_different_seed_different_graph() -> None:
    a = generate_building(SyntheticConfig(6, 8, seed=11, places=True))
    b = generate_building(SyntheticConfig(6, 8, seed=11, places=True))
    c = generate_building(SyntheticConfig(6, 8, seed=12, places=True))
    assert a.to_dict() == b.to_dict()
    assert a.to_dict() != c.to_dict()


@pytest.mark.parametrize("places", [False, True])
def test_generates_ten_thousand_nodes(places: bool) -> None:
    config = SyntheticConfig.for_nodes(10_000, objects_per_room=20, seed=0, places=places)
    g = generate_building(config)
    assert 10_000 <= len(g) < 10_000 + config.num_nodes_per_room
    assert nx.is_connected(room_graph(g))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rooms": -1}, "rooms"),
        ({"objects_per_room": -2}, "objects_per_room"),
        ({"room_size": 0.0}, "room_size"),
        ({"extra_door_probability": 2.0}, "extra_door_probability"),
        ({"places_per_room": 0}, "places_per_room"),
    ],
)
def test_config_rejects_out_of_range(kwargs: dict[str, float], field: str) -> None:
    args: dict[str, float] = {"rooms": 2, "objects_per_room": 2, "seed": 0, **kwargs}
    with pytest.raises(SyntheticError, match=field):
        SyntheticConfig(**args)  # type: ignore[arg-type]


def test_themes_file_rejects_unknown_classes_listing_each() -> None:
    data = {
        "themes": {
            "lab": {"weight": 1.0, "classes": ["chair", "centrifuge"]},
            "void": {"weight": 0.0, "classes": ["desk"]},
        }
    }
    with pytest.raises(SyntheticError) as info:
        parse_themes(data, load_taxonomy())
    assert "centrifuge" in str(info.value) and "themes.void.weight" in str(info.value)


def test_custom_themes_file_is_used(tmp_path: Path) -> None:
    path = tmp_path / "themes.toml"
    path.write_text('[themes.only_beds]\nweight = 1\nclasses = ["bed"]\n')
    g = generate_building(SyntheticConfig(3, 4, seed=0, stray_fraction=0.0, themes_path=path))
    assert {n.label for n in g.nodes_in(Layer.OBJECT)} == {"bed"}
