"""Planner figures, seeded, for the plans' default objective (`Objective.IF_FOUND`): solver
times (exact at 12 rooms, the heuristic at 100 and 1,000, with typical and with low room
probabilities); the heuristic's gap to exact on 200 instances of 9-12 rooms; and the saving of
the optimal order over nearest-first and most-probable-first on synthetic buildings and, when the
house file and spark_dsg are there, the Matterport3D example (`python -m bench.planner_bench`
prints them as JSON). The model is not used: probabilities are seeded stand-ins."""

from __future__ import annotations

import argparse
import hashlib
import json
import statistics
import timeit
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from model.graph.scene_graph import SceneGraph
from model.taxonomy.raw_mapping import load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy
from planner import PlanOptions, StartError, StartNode, Task, TravelCosts, make_plan
from planner.visit_order.exact import solve_exact
from planner.visit_order.greedy import most_probable_first, nearest_first
from planner.visit_order.heuristic import solve_heuristic
from planner.visit_order.problem import Objective, VisitProblem, order_cost

OBJECTIVE = Objective.IF_FOUND  # the plans' default

DEFAULT_HOUSE = (
    Path(__file__).resolve().parents[1] / ".." / "shared/data/mp3d/example_mp3d_scene.house"
)


def random_problem(n: int, rng: np.random.Generator) -> VisitProblem:
    """n rooms at random points (side grows with √n, 5 m per room), 1–3 objects each."""
    side = 5.0 * np.sqrt(n)
    pts = rng.uniform(0.0, side, (n, 2))  # [n, 2]
    start = rng.uniform(0.0, side, 2)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1)  # [n, n]
    k = rng.integers(1, 4, n)
    p = rng.beta(0.7, 2.0, (n, 3)) * (np.arange(3)[None] < k[:, None])  # [n, 3]
    return VisitProblem(
        1.0 - np.prod(1.0 - p, axis=1), np.linalg.norm(pts - start, axis=1), dist, OBJECTIVE
    )


def low_probability_problem(n: int, rng: np.random.Generator, p_max: float) -> VisitProblem:
    """Like `random_problem` but every room has P ~ U(0, p_max): close to a shortest-path tour."""
    base = random_problem(n, rng)
    return VisitProblem(rng.uniform(0.0, p_max, n), base.start_cost, base.dist, OBJECTIVE)


def _gaps(make: Callable[[np.random.Generator], VisitProblem], count: int, seed: int) -> dict:
    """Heuristic vs exact on `count` seeded instances of 9–12 rooms."""
    gaps = []
    for s in range(count):
        prob = make(np.random.default_rng(seed + s))
        exact = order_cost(solve_exact(prob), prob)
        gaps.append(order_cost(solve_heuristic(prob), prob) / exact - 1.0)
    return {
        "instances": len(gaps),
        "max": max(gaps),
        "mean": statistics.mean(gaps),
        "over_2pct": sum(g > 0.02 for g in gaps),
        "equal": sum(g <= 1e-9 for g in gaps),
    }


def _median_s(fn: Callable[[], object], repeats: int) -> float:
    """Median seconds of `repeats` calls (no warm-up)."""
    return statistics.median(timeit.repeat(fn, number=1, repeat=repeats))


def synthetic_building(rng: np.random.Generator, rows: int = 4, cols: int = 4) -> SceneGraph:
    """A jittered grid of rooms: a corridor row, every column off it, 40% side doors; chairs."""
    nodes: list[dict[str, Any]] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[dict[str, str]] = []
    pos = {}
    for r in range(rows):
        for c in range(cols):
            rid = f"r{r}_{c}"
            pos[rid] = (c * 6.0 + rng.uniform(-1, 1), r * 6.0 + rng.uniform(-1, 1), 0.0)
            nodes.append({"id": rid, "layer": "room", "label": "room", "position": list(pos[rid])})
            edges.append({"source": "b", "target": rid})
            for j in range(int(rng.poisson(0.9))):
                oid = f"{rid}_chair{j}"
                p = (pos[rid][0] + rng.uniform(-2, 2), pos[rid][1] + rng.uniform(-2, 2), 0.5)
                nodes.append({"id": oid, "layer": "object", "label": "chair", "position": list(p)})
                edges.append({"source": rid, "target": oid})
    doors = set()
    for c in range(1, cols):  # a corridor along the first row keeps it connected...
        doors.add((f"r0_{c - 1}", f"r0_{c}"))
    for r in range(1, rows):  # ...with every column reached from it
        for c in range(cols):
            doors.add((f"r{r - 1}_{c}", f"r{r}_{c}"))
            if c > 0 and rng.uniform() < 0.4:
                doors.add((f"r{r}_{c - 1}", f"r{r}_{c}"))
    edges += [{"source": a, "target": b, "relation": "adjacent"} for a, b in sorted(doors)]
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges})


def stand_in_affordances(graph: SceneGraph, taxonomy: Taxonomy) -> dict[str, dict[str, float]]:
    """Deterministic stand-in for the model: p_a ∝ 0.2 + u(id, a) over the object's category."""
    mapping = load_raw_mapping(taxonomy=taxonomy)
    out: dict[str, dict[str, float]] = {}
    for node in graph.nodes:
        cls, _ = mapping.resolve_object(node.label, node.raw_label)
        cat = taxonomy.category_of(cls) if cls is not None else None
        if cat is None:
            continue
        w = {
            a: 0.2 + int(hashlib.sha256(f"{node.id}:{a}".encode()).hexdigest()[:8], 16) / 2**32
            for a in cat.affordances
        }
        total = sum(w.values())
        out[node.id] = {a: v / total for a, v in w.items()}
    return out


def _savings(graph: SceneGraph, aff: dict, task: Task, start: str, tax: Taxonomy) -> dict | None:
    """Optimal (make_plan) vs naive orders over the same rooms, from one start."""
    try:
        plan = make_plan(graph, aff, task, StartNode(start), tax, PlanOptions())
    except StartError:  # no candidate reachable from this start
        return None
    if len(plan.room_order) < 2:
        return None
    travel = TravelCosts(graph)
    costs, _ = travel.from_start(StartNode(start))
    rooms = [v.room for v in plan.room_order]
    problem = VisitProblem(
        np.array([v.probability for v in plan.room_order]),
        np.array([costs[r] for r in rooms]),
        travel.between_rooms(rooms),
        plan.objective,
    )
    opt = order_cost(list(range(len(rooms))), problem)  # the plan's own order
    near = order_cost(nearest_first(problem), problem)
    prob = order_cost(most_probable_first(problem), problem)
    return {
        "rooms": len(rooms),
        "method": plan.method.value,
        "vs_nearest": (near - opt) / near if near > 0 else 0.0,
        "vs_most_probable": (prob - opt) / prob if prob > 0 else 0.0,
    }


def _summarize(rows: list[dict]) -> dict[str, float]:
    return {
        "instances": len(rows),
        "mean_rooms": statistics.mean(r["rooms"] for r in rows),
        "saving_vs_nearest_mean": statistics.mean(r["vs_nearest"] for r in rows),
        "saving_vs_nearest_max": max(r["vs_nearest"] for r in rows),
        "saving_vs_most_probable_mean": statistics.mean(r["vs_most_probable"] for r in rows),
        "saving_vs_most_probable_max": max(r["vs_most_probable"] for r in rows),
        "heuristic_plans": sum(r["method"] == "heuristic" for r in rows),
    }


def _mp3d(path: Path, tax: Taxonomy) -> dict[str, Any] | None:
    from model.interop.mp3d import load_mp3d_house

    try:
        graph = load_mp3d_house(path)
    except ImportError:  # spark_dsg, the optional hydra extra
        return None
    aff = stand_in_affordances(graph, tax)
    rows: list[dict] = []
    tasks = []
    rooms = [n.id for n in graph.nodes if n.layer.value == "room"]
    for cat in tax.categories.values():
        for a in cat.affordances:
            task = Task(cat.name, a)
            per_task = [r for s in rooms if (r := _savings(graph, aff, task, s, tax)) is not None]
            if per_task:
                tasks.append(f"{cat.name}/{a}")
                rows += per_task
    if not rows:
        return {"rooms": len(rooms), "tasks": []}
    return {"rooms": len(rooms), "tasks": tasks, **_summarize(rows)}


def run(house: Path | None = DEFAULT_HOUSE, seed: int = 0) -> dict[str, Any]:
    """Compute every figure; see the module docstring."""
    tax = load_taxonomy()
    rng = np.random.default_rng(seed)
    out: dict[str, Any] = {}

    p12 = random_problem(12, rng)
    out["exact_12_rooms_s"] = _median_s(partial(solve_exact, p12), 11)
    for n, reps in ((100, 7), (1000, 3)):
        pn = random_problem(n, rng)
        out[f"heuristic_{n}_rooms_s"] = _median_s(partial(solve_heuristic, pn), reps)
        h = order_cost(solve_heuristic(pn), pn)
        out[f"heuristic_{n}_saving_vs_nearest"] = 1 - h / order_cost(nearest_first(pn), pn)
        out[f"heuristic_{n}_saving_vs_most_probable"] = 1 - h / order_cost(
            most_probable_first(pn), pn
        )

    out["gap_typical"] = _gaps(lambda r: random_problem(int(r.integers(9, 13)), r), 200, 1000)
    out["gap_low_p"] = _gaps(
        lambda r: low_probability_problem(int(r.integers(9, 13)), r, 0.1), 200, 5000
    )
    for n, reps in ((100, 7), (1000, 3)):
        low = low_probability_problem(n, np.random.default_rng(seed + 1), 0.01)
        out[f"heuristic_{n}_rooms_low_p_s"] = _median_s(partial(solve_heuristic, low), reps)
        h = order_cost(solve_heuristic(low), low)
        out[f"heuristic_{n}_low_p_saving_vs_nearest"] = 1 - h / order_cost(nearest_first(low), low)

    rows = []
    task = Task("chair", "dragged")
    for b in range(50):
        r = np.random.default_rng(2000 + b)
        graph = synthetic_building(r)
        aff = stand_in_affordances(graph, tax)
        rooms = [n.id for n in graph.nodes if n.layer.value == "room"]
        start = rooms[int(r.integers(len(rooms)))]
        row = _savings(graph, aff, task, start, tax)
        if row is not None:
            rows.append(row)
    out["synthetic"] = _summarize(rows)
    if house is not None and Path(house).exists():
        out["mp3d"] = _mp3d(Path(house), tax)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--house", type=Path, default=DEFAULT_HOUSE, help="Matterport3D .house")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    print(json.dumps(run(args.house, args.seed), indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
