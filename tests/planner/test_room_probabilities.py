"""make_plan with the estimator's room probabilities: unobserved rooms, conditioning, fallback."""

from __future__ import annotations

import math

import pytest

from model.taxonomy.taxonomy import load_taxonomy
from planner import AffordanceError, OptionsError, Plan, PlanOptions, StartNode, Task, make_plan
from planner.room_probability import after_failures, independence_product
from tests.planner.builders import build, probs, tiny_mapping

TAX = load_taxonomy()
MAPPING = tiny_mapping()
DRAG = Task("chair", "dragged")


def house():
    """Rooms on a line 0-10-20-30 m: chairs c1 (r1), c2 and c3 (r2); none in r3 or r4."""
    return build(
        {"r1": (0, 0, 0), "r2": (10, 0, 0), "r3": (20, 0, 0), "r4": (30, 0, 0)},
        [
            ("c1", "r1", "chair", (1, 0, 0)),
            ("c2", "r2", "chair", (10, 2, 0)),
            ("c3", "r2", "chair", (11, 0, 0)),
            ("t1", "r3", "table", (20, 1, 0)),
        ],
        adjacent=[("r1", "r2"), ("r2", "r3"), ("r3", "r4")],
    )


P = probs({"c1": 0.2, "c2": 0.5, "c3": 0.4})
ROOMS = {"r1": 0.15, "r2": 0.3, "r3": 0.05, "r4": 0.9}


def plan(rooms=ROOMS, start="r1", **opts) -> Plan:
    return make_plan(house(), P, DRAG, StartNode(start), TAX, PlanOptions(**opts), MAPPING, rooms)


def test_model_rooms_set_order_probabilities_and_success() -> None:
    result = plan()
    visits = {v.room: v for v in result.room_order}
    assert set(visits) == {"r1", "r2", "r3", "r4"}
    for r, p in ROOMS.items():
        assert visits[r].probability == pytest.approx(p)  # the model's, not the product
    assert result.success_probability == pytest.approx(1 - math.prod(1 - p for p in ROOMS.values()))
    assert result.room_source == "model"
    assert result.to_dict()["room_probabilities"] == "model"
    assert not any("independence product" in w for w in result.warnings)
    # r4 holds no candidate but is the likeliest room: it is in the order, marked unobserved.
    assert visits["r4"].observed_candidates == 0
    assert visits["r2"].observed_candidates == 2 and visits["r1"].observed_candidates == 1
    assert result.room_order[0].room == "r1"  # zero cost from the start


def test_targets_still_come_from_the_object_estimates() -> None:
    result = plan()
    assert {t.id for t in result.targets} == {"c1", "c2", "c3"}
    assert {t.id: t.probability for t in result.targets} == pytest.approx(
        {"c1": 0.2, "c2": 0.5, "c3": 0.4}
    )


def test_include_unobserved_false_keeps_candidate_rooms_only() -> None:
    result = plan(include_unobserved=False)
    assert {v.room for v in result.room_order} == {"r1", "r2"}
    assert all(v.observed_candidates > 0 for v in result.room_order)
    assert result.room_order[0].probability in (pytest.approx(0.15), pytest.approx(0.3))


def test_without_room_probabilities_the_independence_product_is_used_and_said() -> None:
    result = plan(rooms=None)
    visits = {v.room: v.probability for v in result.room_order}
    assert visits == pytest.approx({"r1": 0.2, "r2": 1 - 0.5 * 0.6})
    assert result.room_source == "independence_product"
    assert any("no room-level estimates" in w for w in result.warnings)


def test_tried_objects_condition_their_room_by_bayes() -> None:
    result = plan(excluded=frozenset({"c2"}))
    visits = {v.room: v for v in result.room_order}
    # (0.3 - 0.5) / 0.5 < 0: floored at c3's own 0.4, as r2 still holds c3
    assert visits["r2"].probability == pytest.approx(0.4)
    result = plan(rooms={**ROOMS, "r2": 0.8}, excluded=frozenset({"c2"}))
    visits = {v.room: v for v in result.room_order}
    assert visits["r2"].probability == pytest.approx((0.8 - 0.5) / (1 - 0.5))
    assert visits["r2"].observed_candidates == 1  # c3 is still a candidate
    assert "c2" not in {t.id for t in result.targets}


def test_after_failures_and_independence_product() -> None:
    assert independence_product([0.5, 0.5]) == pytest.approx(0.75)
    assert independence_product([]) == 0.0
    assert after_failures(0.9, []) == 0.9
    assert after_failures(0.9, [0.5]) == pytest.approx(0.8)
    assert after_failures(0.3, [0.5]) == 0.0  # floored
    assert after_failures(0.3, [0.5], [0.25]) == 0.25  # ... at a remaining candidate
    assert after_failures(0.9, [1.0]) == 0.0
    # Under independence the rule gives the product of the untried objects.
    ps = [0.3, 0.6, 0.2]
    assert after_failures(independence_product(ps), ps[:1]) == pytest.approx(
        independence_product(ps[1:])
    )


def test_visited_and_excluded_rooms_leave_the_order() -> None:
    result = plan(visited=frozenset({"r4"}), excluded=frozenset({"r3"}))
    assert {v.room for v in result.room_order} == {"r1", "r2"}


def test_replanning_after_a_failed_room_is_the_conditional_plan() -> None:
    first = plan()
    order = [v.room for v in first.room_order]
    head = first.room_order[0]
    again = plan(start=head.room, visited=frozenset({head.room}))
    assert [v.room for v in again.room_order] == order[1:]
    assert first.expected_cost == pytest.approx(
        head.arrival_cost + (1 - head.probability) * again.expected_cost
    )
    assert head.room not in {t.room for t in again.targets}


def test_unreachable_unobserved_rooms_are_left_out_with_a_warning() -> None:
    g = build(
        {"r1": (0, 0, 0), "r2": (10, 0, 0), "island": (50, 0, 0)},
        [("c1", "r1", "chair", None), ("c2", "r2", "chair", None)],
        adjacent=[("r1", "r2")],
    )
    result = make_plan(
        g,
        probs({"c1": 0.2, "c2": 0.5}),
        DRAG,
        StartNode("r1"),
        TAX,
        mapping=MAPPING,
        room_probabilities={"r1": 0.2, "r2": 0.5, "island": 0.9},
    )
    assert {v.room for v in result.room_order} == {"r1", "r2"}
    assert any(
        "1 room(s) without observed candidates cannot be reached" in w for w in result.warnings
    )


def test_candidate_rooms_missing_from_the_mapping_fall_back_per_room() -> None:
    result = plan(rooms={"r1": 0.15, "r4": 0.9})
    visits = {v.room: v.probability for v in result.room_order}
    assert visits == pytest.approx({"r1": 0.15, "r2": 0.7, "r4": 0.9})  # r3 not named: left out
    assert any("no room probability for 1 room(s)" in w and "'r2'" in w for w in result.warnings)


def test_zero_probability_rooms_are_left_out() -> None:
    result = plan(rooms={**ROOMS, "r3": 0.0})
    assert "r3" not in {v.room for v in result.room_order}


def test_bad_room_probabilities_name_every_problem() -> None:
    with pytest.raises(AffordanceError) as err:
        plan(rooms={"r1": 1.5, "c1": 0.2, "nowhere": 0.1, "r2": float("nan"), "r3": True})
    locs = {tuple(p.loc) for p in err.value.problems}
    assert locs == {
        ("room_probabilities", "r1"),
        ("room_probabilities", "c1"),
        ("room_probabilities", "nowhere"),
        ("room_probabilities", "r2"),
        ("room_probabilities", "r3"),
    }


def test_include_unobserved_is_a_strict_bool() -> None:
    with pytest.raises(OptionsError):
        PlanOptions(include_unobserved=1)  # type: ignore[arg-type]
    assert PlanOptions().include_unobserved is True
