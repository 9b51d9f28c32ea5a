"""Work bounds of one plan: refused early over the documented limits, stopped by a budget,
bounded memory at the limits, finite costs, permutations and input-order independence."""

from __future__ import annotations

import math
import threading
import time
import tracemalloc
from typing import Any

import numpy as np
import pytest

from model.graph.scene_graph import SceneGraph
from model.taxonomy.taxonomy import load_taxonomy
from planner import PlannerError, PlanOptions, StartNode, StartPosition, Task, make_plan
from planner import limits as plan_limits
from planner.limits import (
    MAX_ORDER_ROOMS,
    PlanTooLargeError,
    WorkBudget,
    WorkCancelled,
    check_path_work,
)
from planner.visit_order.heuristic import solve_heuristic
from planner.visit_order.problem import VisitProblem
from tests.planner.builders import build, probs, tiny_mapping

TAX = load_taxonomy()
MAPPING = tiny_mapping()
DRAG = Task("chair", "dragged")


def grid(rooms: int, adjacent: bool = True, chairs: bool = True) -> SceneGraph:
    """`rooms` rooms on a square grid 5 m apart (grid `adjacent` edges), a chair in each."""
    side = math.ceil(math.sqrt(rooms))
    nodes: list[dict[str, Any]] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[dict[str, Any]] = []
    for r in range(rooms):
        x, y = 5.0 * (r % side), 5.0 * (r // side)
        nodes.append({"id": f"r{r}", "layer": "room", "label": "room", "position": [x, y, 0]})
        edges.append({"source": "b", "target": f"r{r}"})
        if chairs:
            c = {"id": f"c{r}", "layer": "object", "label": "chair", "position": [x + 1, y, 0]}
            nodes.append(c)
            edges.append({"source": f"r{r}", "target": f"c{r}"})
        if adjacent and r % side:
            edges.append({"source": f"r{r - 1}", "target": f"r{r}", "relation": "adjacent"})
        if adjacent and r >= side:
            edges.append({"source": f"r{r - side}", "target": f"r{r}", "relation": "adjacent"})
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges})


def chairs(rooms: int, p: float = 0.5) -> dict[str, dict[str, float]]:
    return probs({f"c{r}": p for r in range(rooms)})


def plan(graph: SceneGraph, aff: dict[str, Any], budget: WorkBudget | None = None, **opts: Any):
    return make_plan(
        graph, aff, DRAG, StartNode("r0"), TAX, PlanOptions(**opts), MAPPING, budget=budget
    )


def test_too_many_candidate_rooms_is_refused_before_any_path_is_computed() -> None:
    rooms = MAX_ORDER_ROOMS + 1
    budget = WorkBudget()
    with pytest.raises(PlanTooLargeError) as info:
        plan(grid(rooms), chairs(rooms), budget)
    err = info.value
    assert (err.value, err.limit) == (rooms, MAX_ORDER_ROOMS)
    assert "min_probability" in str(err) and f"{MAX_ORDER_ROOMS:,}" in str(err)
    assert budget.checks == 0  # refused before the room-to-room paths and the heuristic


def test_min_probability_brings_a_large_building_back_under_the_limit() -> None:
    rooms = MAX_ORDER_ROOMS + 1
    aff = {**chairs(rooms, 0.05), **probs({f"c{r}": 0.9 for r in range(20)})}
    result = plan(grid(rooms, adjacent=False), aff, min_probability=0.5)
    assert len(result.room_order) == 20


def test_path_work_over_its_limit_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(plan_limits, "MAX_PATH_WORK", 1_000)
    with pytest.raises(PlanTooLargeError, match="shortest-path work") as info:
        plan(grid(30), chairs(30))
    assert info.value.limit == 1_000
    # rooms × (V + 2E) on a 6 × 5 grid: 5 · 5 edges along the rows, 6 · 4 across
    assert info.value.value == 30 * (30 + 2 * (5 * 5 + 6 * 4))


def test_path_work_formula() -> None:
    check_path_work(1_000, 20_000, 40_000)  # 1e8: at the limit, accepted
    with pytest.raises(PlanTooLargeError):
        check_path_work(1_001, 20_000, 40_000)


def test_plan_at_the_room_limit_finishes_within_a_memory_bound() -> None:
    """The worst case the limits admit for the visit order: MAX_ORDER_ROOMS candidate rooms
    with low P (the whole order matters), shortest paths on a grid."""
    rooms = MAX_ORDER_ROOMS
    graph, aff = grid(rooms), chairs(rooms, 0.01)
    tracemalloc.start()
    try:
        result = plan(graph, aff, budget=WorkBudget())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert sorted(v.room for v in result.room_order) == sorted(f"r{r}" for r in range(rooms))
    assert peak < 1_000_000_000  # ≤ 1 GB per request at the limits (measured ~0.2 GB)


def test_a_set_cancel_event_stops_the_paths() -> None:
    event = threading.Event()
    event.set()
    budget = WorkBudget(cancel=event)
    with pytest.raises(WorkCancelled):
        plan(grid(200), chairs(200), budget)
    assert budget.checks == 1  # the first batch of shortest paths


def test_a_passed_deadline_stops_the_heuristic() -> None:
    problem = VisitProblem(
        np.full(50, 0.1),
        np.arange(50, dtype=np.float64),
        np.abs(np.subtract.outer(*[np.arange(50.0)] * 2)),
    )
    budget = WorkBudget(deadline=time.monotonic() - 1.0)
    with pytest.raises(WorkCancelled, match="deadline"):
        solve_heuristic(problem, budget=budget)


def test_the_heuristic_checks_its_budget_every_sweep() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 100, (80, 2))
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    problem = VisitProblem(rng.uniform(0, 0.05, 80), np.linalg.norm(pts, axis=1), dist)
    budget = WorkBudget(deadline=time.monotonic() + 3600)
    order = solve_heuristic(problem, budget=budget)
    assert sorted(order) == list(range(80))
    assert budget.checks >= 2  # at least one improving sweep and the last one


def test_visit_problem_refuses_non_finite_costs() -> None:
    with pytest.raises(ValueError, match="finite"):
        VisitProblem(np.array([0.5, 0.5]), np.array([1.0, math.inf]), np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        VisitProblem(np.array([0.5, 1.5]), np.ones(2), np.zeros((2, 2)))


@pytest.mark.parametrize("adjacent", [True, False])
def test_coordinates_whose_distances_overflow_are_an_error_not_a_wrong_order(
    adjacent: bool,
) -> None:
    far = build(
        {"r1": (-1e308, 0, 0), "r2": (1e308, 0, 0), "r3": (0, 0, 0)},
        [("c1", "r1", "chair", None), ("c2", "r2", "chair", None), ("c3", "r3", "chair", None)],
        adjacent=[("r1", "r3"), ("r2", "r3")] if adjacent else (),
    )
    aff = probs({"c1": 0.5, "c2": 0.5, "c3": 0.5})
    with pytest.raises(PlannerError, match="overflow"):
        make_plan(far, aff, DRAG, StartNode("r3"), TAX, PlanOptions(), MAPPING)


def test_a_start_position_too_far_to_measure_is_an_error() -> None:
    g = build({"r1": (-1e308, 0, 0), "r2": (0, 0, 0)}, [("c1", "r1", "chair", None)])
    with pytest.raises(PlannerError, match="overflows"):
        make_plan(
            g,
            probs({"c1": 0.5}),
            DRAG,
            StartPosition((1e308, 0.0, 0.0)),
            TAX,
            PlanOptions(),
            MAPPING,
        )


def _mirror(rooms: dict[str, Any], objects: list[tuple[str, str, str, Any]], reverse: bool):
    r = dict(reversed(list(rooms.items()))) if reverse else rooms
    o = list(reversed(objects)) if reverse else objects
    return build(r, o, adjacent=[("a", "m"), ("m", "z")])


def test_input_order_never_decides_ties() -> None:
    """Rooms a and z mirror each other about the start m, with equal chairs: the answer is the
    same whichever order the nodes come in (tied targets go to the smaller id)."""
    rooms = {"a": (-5, 0, 0), "m": (0, 0, 0), "z": (5, 0, 0)}
    objects = [("ca", "a", "chair", (-5, 1, 0)), ("cz", "z", "chair", (5, 1, 0))]
    aff = probs({"ca": 0.6, "cz": 0.6})
    plans = [
        make_plan(
            _mirror(rooms, objects, rev), aff, DRAG, StartNode("m"), TAX, PlanOptions(), MAPPING
        ).to_dict()
        for rev in (False, True)
    ]
    assert plans[0] == plans[1]
    assert [t["id"] for t in plans[0]["targets"]] == ["ca", "cz"]


def test_one_budget_type_for_the_planner_and_the_model() -> None:
    """The planner's budget is the model's: one object stops label work and paths alike."""
    import model.work_budget as model_budget

    assert WorkBudget is model_budget.WorkBudget and WorkCancelled is model_budget.WorkCancelled
    budget = WorkBudget(cancel=threading.Event())
    budget.check()
    budget.cancel.set()  # type: ignore[union-attr]
    with pytest.raises(WorkCancelled, match="cancelled"):
        budget.check()
    with pytest.raises(WorkCancelled, match="deadline"):
        WorkBudget(deadline=time.monotonic() - 1.0).check()
