"""Travel cost: every mode and fallback, and start validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner import CostMode, StartError, StartNode, StartPosition, TravelCosts
from tests.planner.builders import build


def test_straight_line_without_connectivity() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (3, 4, 0), "r3": (6, 8, 0)},
        [("c1", "r2", "chair", (3, 5, 0))],
    )
    tc = TravelCosts(g)
    assert tc.mode is CostMode.STRAIGHT_LINE and tc.warnings == []
    costs, attached = tc.from_start(StartPosition((0.0, 0.0, 0.0)))
    assert attached is None
    assert costs == {"r1": 0.0, "r2": 5.0, "r3": 10.0}
    assert tc.between_rooms(["r1", "r3"]) == pytest.approx(np.array([[0, 10], [10, 0]]))
    assert tc.object_access("c1") == ("r2", 1.0, True)


def test_room_adjacency_shortest_path_and_unreachable_room() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (4, 0, 0), "r3": (4, 3, 0), "r4": (1, 0, 0)},
        [],
        adjacent=[("r1", "r2"), ("r2", "r3")],
    )
    tc = TravelCosts(g)
    assert tc.mode is CostMode.SHORTEST_PATH
    costs, attached = tc.from_start(StartNode("r1"))
    assert attached == "r1"
    assert costs["r3"] == pytest.approx(7.0)  # along r1-r2-r3, not the 5 m straight line
    assert "r4" not in costs  # no adjacent edge: unreachable, even though it is 1 m away
    d = tc.between_rooms(["r1", "r3", "r4"])
    assert d[0, 1] == pytest.approx(7.0) and math.isinf(d[0, 2])


def test_place_layer_paths_and_objects_reached_through_their_place() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (10, 0, 0)},
        [("c1", "p2", "chair", (12, 1, 0))],
        adjacent=[("p1", "p2")],
        places={"p1": ("r1", (0, 2, 0)), "p2": ("r2", (12, 2, 0))},
    )
    tc = TravelCosts(g)
    assert tc.mode is CostMode.SHORTEST_PATH
    costs, _ = tc.from_start(StartNode("r1"))
    # r1 → p1 is 2, p1 → p2 is 12, p2 → r2 is hypot(2, 2)
    assert costs["p2"] == pytest.approx(14.0)
    assert costs["r2"] == pytest.approx(14.0 + math.hypot(2, 2))
    assert tc.object_access("c1") == ("p2", 1.0, True)


def test_start_position_attaches_to_nearest_node() -> None:
    g = build({"r1": (0, 0, 0), "r2": (10, 0, 0)}, [], adjacent=[("r1", "r2")])
    costs, attached = TravelCosts(g).from_start(StartPosition((9.0, 0.0, 0.0)))
    assert attached == "r2"
    assert costs == {"r2": pytest.approx(1.0), "r1": pytest.approx(11.0)}


def test_room_without_position_uses_object_centroid() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": None},
        [("c1", "r2", "chair", (4, 0, 0)), ("t1", "r2", "table", (6, 2, 0))],
    )
    tc = TravelCosts(g)
    assert tc.mode is CostMode.STRAIGHT_LINE
    assert tc.positions["r2"] == (5.0, 1.0, 0.0)
    assert any("'r2' has no position" in w and "centroid" in w for w in tc.warnings)
    costs, _ = tc.from_start(StartNode("r1"))
    assert costs["r2"] == pytest.approx(math.hypot(5, 1))


def test_hop_count_fallback_without_adjacency() -> None:
    g = build({"r1": None, "r2": None, "r3": (1, 1, 0)}, [("c1", "r2", "chair", None)])
    tc = TravelCosts(g)
    assert tc.mode is CostMode.HOP_COUNT
    assert any("hop counts" in w for w in tc.warnings)
    costs, _ = tc.from_start(StartNode("r1"))
    assert costs["r2"] == 2.0 and costs["r3"] == 2.0  # via the building
    assert tc.object_access("c1") == ("r2", 1.0, True)


def test_hop_count_fallback_with_adjacency() -> None:
    g = build({"r1": None, "r2": None, "r3": None}, [], adjacent=[("r1", "r2"), ("r2", "r3")])
    tc = TravelCosts(g)
    assert tc.mode is CostMode.HOP_COUNT
    costs, _ = tc.from_start(StartNode("r1"))
    assert costs == {"r1": 0.0, "r2": 1.0, "r3": 2.0}
    with pytest.raises(StartError, match="give a start room or place id"):
        tc.from_start(StartPosition((0.0, 0.0, 0.0)))


@pytest.mark.parametrize(
    ("start", "fragment", "node_id"),
    [
        (StartNode("nowhere"), "not in the graph", "nowhere"),
        (StartNode("c1"), "in the object layer", "c1"),
        (StartNode("b"), "in the building layer", "b"),
    ],
)
def test_bad_start(start: StartNode, fragment: str, node_id: str | None) -> None:
    g = build({"r1": (0, 0, 0)}, [("c1", "r1", "chair", None)])
    with pytest.raises(StartError, match=fragment) as info:
        TravelCosts(g).from_start(start)
    assert info.value.node_id == node_id


@pytest.mark.parametrize("position", [(0.0, float("nan"), 0.0), (0.0, 1.0), (0.0, True, 1.0)])
def test_bad_start_position_is_refused_on_construction(position: tuple[float, ...]) -> None:
    with pytest.raises(StartError, match="3 finite numbers") as info:
        StartPosition(position)  # type: ignore[arg-type]
    assert info.value.node_id is None


def test_path_follows_adjacency_and_is_empty_when_unreachable() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (4, 0, 0), "r3": (4, 3, 0), "r4": (1, 0, 0)},
        [],
        adjacent=[("r1", "r2"), ("r2", "r3")],
    )
    tc = TravelCosts(g)
    assert tc.path("r1", "r3") == ("r1", "r2", "r3")  # not the straight 5 m line
    assert tc.path("r1", "r4") == ()
    assert tc.path("r3", "r3") == ("r3",)
    straight = TravelCosts(build({"r1": (0, 0, 0), "r2": (3, 4, 0)}, []))
    assert straight.path("r1", "r2") == ("r1", "r2")
    assert straight.path(None, "r2") == ("r2",)


def test_path_within_the_leg_cost_searches_no_farther() -> None:
    # a corridor r1 - r2 - r3 (7 m), and a branch r1 - r9 of 50 m the search need not explore
    g = build(
        {"r1": (0, 0, 0), "r2": (4, 0, 0), "r3": (4, 3, 0), "r9": (-50, 0, 0)},
        [],
        adjacent=[("r1", "r2"), ("r2", "r3"), ("r1", "r9")],
    )
    tc = TravelCosts(g)
    leg = float(tc.between_rooms(["r1", "r3"])[0, 1])
    assert leg == pytest.approx(7.0)
    assert tc.path("r1", "r3", within=leg) == tc.path("r1", "r3") == ("r1", "r2", "r3")
    assert tc.path("r1", "r3", within=6.9) == ()  # the target lies beyond the limit
