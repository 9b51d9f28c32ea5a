"""make_plan end to end: targets, room order, replanning, output shape and input errors."""

from __future__ import annotations

import itertools
import json
import math

import pytest

from model.taxonomy.taxonomy import load_taxonomy
from planner import (
    AffordanceError,
    Objective,
    OptionsError,
    Plan,
    PlanOptions,
    StartError,
    StartNode,
    StartPosition,
    Task,
    TaskParseError,
    make_plan,
    score,
)
from planner.travel_cost import CostMode
from tests.planner.builders import build, probs, tiny_mapping

TAX = load_taxonomy()
MAPPING = tiny_mapping()
DRAG = Task("chair", "dragged", "fetch a chair to drag")


def house():
    """Four rooms on a line 0-10-20-30 m; chairs in r1, r2 (two), r4; a table in r3."""
    return build(
        {"r1": (0, 0, 0), "r2": (10, 0, 0), "r3": (20, 0, 0), "r4": (30, 0, 0)},
        [
            ("c1", "r1", "chair", (1, 0, 0)),
            ("c2", "r2", "chair", (10, 2, 0)),
            ("c3", "r2", "office chair", (11, 0, 0)),
            ("t1", "r3", "table", (20, 1, 0)),
            ("c4", "r4", "chair", (30, 0, 0)),
        ],
    )


P = probs({"c1": 0.1, "c2": 0.5, "c3": 0.5, "c4": 0.9})


def plan(graph=None, aff=None, start=None, **opts) -> Plan:
    return make_plan(
        graph if graph is not None else house(),
        aff if aff is not None else P,
        DRAG,
        start if start is not None else StartNode("r1"),
        TAX,
        PlanOptions(**opts),
        mapping=MAPPING,
    )


def test_targets_ranked_by_documented_score() -> None:
    result = plan(cost_weight=0.1)
    ids = [t.id for t in result.targets]
    assert sorted(ids) == ["c1", "c2", "c3", "c4"]  # the raw-label 'office chair' counts
    for t in result.targets:
        assert t.score == pytest.approx(score(t.probability, t.travel_cost, 0.1))
        assert t.score == pytest.approx(t.probability / (1 + 0.1 * t.travel_cost))
    assert [t.score for t in result.targets] == sorted(
        (t.score for t in result.targets), reverse=True
    )
    c3 = next(t for t in result.targets if t.id == "c3")
    assert c3.travel_cost == pytest.approx(10.0 + 1.0)  # start room → r2 → object


def test_max_targets_and_min_probability() -> None:
    result = plan(max_targets=2, min_probability=0.4)
    assert len(result.targets) == 2
    assert all(t.probability >= 0.4 for t in result.targets)
    assert "r1" not in [v.room for v in result.room_order]  # c1 (0.1) is below the threshold


def test_cost_weight_zero_ranks_by_probability() -> None:
    assert plan(cost_weight=0.0).targets[0].id == "c4"


def test_room_order_is_optimal_and_reported() -> None:
    result = plan()
    rooms = [v.room for v in result.room_order]
    assert rooms == ["r1", "r2", "r4"]  # a line: no reason to skip ahead
    r2 = result.room_order[1]
    assert r2.probability == pytest.approx(1 - 0.5 * 0.5)
    assert [v.arrival_cost for v in result.room_order] == pytest.approx([0.0, 10.0, 30.0])
    assert result.expected_cost == pytest.approx(0 + 10 * 0.9 + 20 * 0.9 * 0.25)
    assert result.success_probability == pytest.approx(1 - 0.9 * 0.25 * 0.1)
    assert result.method == "exact" and result.cost_mode is CostMode.STRAIGHT_LINE


def test_objective_orders_for_the_cost_given_found_by_default() -> None:
    # start between a near room that rarely holds a chair to drag and a far one that often does
    graph = build(
        {"near": (8, 0, 0), "s": (10, 0, 0), "far": (16, 0, 0)},
        [("ca", "near", "chair", (8, 0, 0)), ("cb", "far", "chair", (16, 0, 0))],
    )
    aff = probs({"ca": 0.2, "cb": 0.6})
    found = plan(graph, aff, StartNode("s"))
    assert found.objective is Objective.IF_FOUND
    assert [v.room for v in found.room_order] == ["far", "near"]
    none_found = 0.8 * 0.4
    assert found.expected_cost == pytest.approx(6 + 8 * 0.4)
    assert found.expected_cost_if_found == pytest.approx(
        6 + 8 * (0.4 - none_found) / (1 - none_found)
    )
    plain = plan(graph, aff, StartNode("s"), objective=Objective.EXPECTED)
    assert [v.room for v in plain.room_order] == ["near", "far"]
    assert plain.expected_cost == pytest.approx(2 + 8 * 0.8)
    assert plain.expected_cost < found.expected_cost
    assert plain.expected_cost_if_found > found.expected_cost_if_found  # type: ignore[operator]
    assert plain.to_dict()["objective"] == "expected"
    with pytest.raises(OptionsError, match="objective"):
        PlanOptions(objective="cheapest")  # type: ignore[arg-type]


def test_heuristic_method_is_reported() -> None:
    exact = plan(exact_max_rooms=12)
    heur = plan(exact_max_rooms=0)
    assert heur.method == "heuristic"
    assert heur.expected_cost == pytest.approx(exact.expected_cost)


def test_to_dict_shape_is_json_ready() -> None:
    d = plan().to_dict()
    assert list(d) == [
        "task",
        "targets",
        "room_order",
        "expected_cost",
        "expected_cost_if_found",
        "objective",
        "success_probability",
        "method",
        "room_probabilities",
        "warnings",
        "unreachable",
    ]
    assert d["task"] == {"category": "chair", "affordance": "dragged", "text": DRAG.text}
    assert set(d["targets"][0]) == {"id", "room", "probability", "travel_cost", "score"}
    assert set(d["room_order"][0]) == {
        "room",
        "probability",
        "arrival_cost",
        "observed_candidates",
        "path",
    }
    assert d["room_probabilities"] == "independence_product"
    json.dumps(d, allow_nan=False)


def test_replanning_with_visited_gives_the_conditional_order() -> None:
    g = build(
        {
            "r1": (0, 0, 0),
            "r2": (8, 3, 0),
            "r3": (-4, 6, 0),
            "r4": (5, -7, 0),
            "r5": (12, 9, 0),
        },
        [(f"c{i}", f"r{i}", "chair", None) for i in range(2, 6)],
    )
    aff = probs({"c2": 0.3, "c3": 0.6, "c4": 0.45, "c5": 0.8})
    first = plan(g, aff, StartNode("r1"))
    order = [v.room for v in first.room_order]
    head = first.room_order[0]
    again = plan(g, aff, StartNode(head.room), visited=frozenset({head.room}))
    assert [v.room for v in again.room_order] == order[1:]
    # Bellman: E = d(start, π1) + (1 - P_π1) · E(rest | π1 failed)
    assert first.expected_cost == pytest.approx(
        head.arrival_cost + (1 - head.probability) * again.expected_cost
    )
    assert head.room not in [t.room for t in again.targets]


def test_excluded_objects_and_rooms() -> None:
    result = plan(excluded=frozenset({"c4", "c2"}))
    assert {t.id for t in result.targets} == {"c1", "c3"}
    assert result.room_order[1].probability == pytest.approx(0.5)
    result = plan(excluded=frozenset({"r2"}))
    assert "r2" not in [v.room for v in result.room_order]


def test_unreachable_candidates_are_reported_not_dropped() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (5, 0, 0), "r3": (1, 0, 0)},
        [("c2", "r2", "chair", None), ("c3", "r3", "chair", None)],
        adjacent=[("r1", "r2")],
    )
    result = plan(g, probs({"c2": 0.5, "c3": 0.9}))
    assert [t.id for t in result.targets] == ["c2"]
    assert [u.to_dict() for u in result.unreachable] == [
        {"id": "c3", "room": "r3", "reason": "no path from start node 'r1' to room 'r3'"}
    ]
    assert any("cannot be reached" in w for w in result.warnings)
    d = result.to_dict()
    assert all(math.isfinite(t["travel_cost"]) for t in d["targets"])
    json.dumps(d, allow_nan=False)


def test_start_from_which_no_candidate_is_reachable() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (5, 0, 0), "r3": (9, 0, 0)},
        [("c3", "r3", "chair", None)],
        adjacent=[("r1", "r2")],
    )
    with pytest.raises(StartError, match="no candidate room is reachable from 'r1'") as info:
        plan(g, probs({"c3": 0.9}))
    assert info.value.node_id == "r1"


def test_hop_count_plan_warns() -> None:
    g = build({"r1": None, "r2": None}, [("c2", "r2", "chair", None)])
    result = plan(g, probs({"c2": 0.7}))
    assert result.cost_mode is CostMode.HOP_COUNT
    assert result.targets[0].travel_cost == 3.0  # r1 → b → r2 → c2
    assert any("hop counts" in w for w in result.warnings)


def test_start_position() -> None:
    result = plan(start=StartPosition((29.0, 0.0, 0.0)), cost_weight=0.0)
    assert result.room_order[0].room == "r4"
    assert result.room_order[0].arrival_cost == pytest.approx(1.0)


def test_no_candidates_gives_empty_plan_with_warning() -> None:
    result = make_plan(house(), P, Task("fabric", "floor"), StartNode("r1"), TAX, mapping=MAPPING)
    assert result.targets == () and result.room_order == ()
    assert result.success_probability == 0.0 and result.expected_cost == 0.0
    assert any("no object of category 'fabric'" in w for w in result.warnings)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"max_targets": 0}, "max_targets"),
        ({"max_targets": True}, "max_targets"),
        ({"min_probability": 1.5}, "min_probability"),
        ({"min_probability": float("nan")}, "min_probability"),
        ({"cost_weight": -1.0}, "cost_weight"),
        ({"exact_max_rooms": 17}, "exact_max_rooms"),
        ({"visited": "r1"}, "visited"),
    ],
)
def test_option_ranges(kwargs: dict, field: str) -> None:
    with pytest.raises(OptionsError) as info:
        PlanOptions(**kwargs)
    assert [p.loc[1] for p in info.value.problems] == [field]


def test_option_ids_checked_against_graph_all_at_once() -> None:
    with pytest.raises(OptionsError) as info:
        plan(visited=frozenset({"ghost", "c1"}), excluded=frozenset({"nobody"}))
    assert sorted(str(p) for p in info.value.problems) == [
        "options.excluded.nobody: node is not in the graph",
        "options.visited.c1: is in the object layer; visited must list room ids",
        "options.visited.ghost: node is not in the graph",
    ]


def test_affordance_errors_name_every_node() -> None:
    bad = {"c1": {"dragged": 1.2}, "c2": {"carried": 0.5}, "c4": P["c4"], "zz": {"dragged": 0.1}}
    with pytest.raises(AffordanceError) as info:
        plan(aff=bad)
    where = sorted(p.loc[1] for p in info.value.problems)
    assert where == ["c1", "c2", "c3", "zz"]  # out of range, wrong key, missing, unknown node


def test_invalid_task_object_rejected() -> None:
    with pytest.raises(TaskParseError):
        make_plan(house(), P, Task("chair", "poured"), StartNode("r1"), TAX, mapping=MAPPING)


def test_room_order_paths_are_the_legs_the_costs_measure() -> None:
    straight = plan()
    assert [v.path for v in straight.room_order] == [("r1",), ("r1", "r2"), ("r2", "r4")]
    # Rooms on a line joined only through places: each leg runs room → place ... place → room,
    # and its length is the leg's arrival-cost increment.
    g = build(
        {"r1": (0, 0, 0), "r2": (10, 0, 0), "r3": (20, 0, 0)},
        [("c2", "r2", "chair", (10, 1, 0)), ("c3", "r3", "chair", (20, 1, 0))],
        adjacent=[("p1", "p2"), ("p2", "p3")],
        places={"p1": ("r1", (0, 2, 0)), "p2": ("r2", (10, 2, 0)), "p3": ("r3", (20, 2, 0))},
    )
    result = plan(g, probs({"c2": 0.5, "c3": 0.9}))
    assert result.cost_mode is CostMode.SHORTEST_PATH
    assert [v.path for v in result.room_order] == [
        ("r1", "p1", "p2", "r2"),
        ("r2", "p2", "p3", "r3"),
    ]
    pos = {n.id: n.position for n in g.nodes if n.position is not None}
    previous = 0.0
    for visit in result.room_order:
        length = sum(math.dist(pos[a], pos[b]) for a, b in itertools.pairwise(visit.path))
        assert visit.arrival_cost - previous == pytest.approx(length)
        previous = visit.arrival_cost


def test_paths_from_a_start_position_and_in_hop_counts() -> None:
    from_position = plan(start=StartPosition((29.0, 0.0, 0.0)), cost_weight=0.0)
    assert from_position.room_order[0].path == ("r4",)  # straight from the point
    hops = plan(build({"r1": None, "r2": None}, [("c2", "r2", "chair", None)]), probs({"c2": 0.7}))
    assert hops.room_order[0].path == ("r1", "b", "r2")  # the containment tree
