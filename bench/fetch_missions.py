"""Simulated fetch missions on the held-out HM3D test buildings (`make bench`;
`python -m bench.fetch_missions [--draws N] [--out FILE]`): each building on a seeded synthetic
layout, observed partially, walked in each strategy's room order until a room whose full graph
holds a true target (docs/planning.md describes the strategies). Intervals bootstrap the scenes.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import networkx as nx
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from model.data.encoding import EncodedGraph
from model.evaluation.success_estimators import ObjectSuccess
from model.evaluation.truth import observed, room_rows, room_truth
from model.graph.scene_graph import Edge, Layer, Node, Position, Relation, SceneGraph
from model.taxonomy.taxonomy import Taxonomy
from planner import Objective, PlanOptions, StartNode, Task, make_plan

# One task per category is the headline; the JSON holds all 12 (category, affordance) pairs.
HEADLINE = {
    "chair": "dragged",
    "fabric": "wet_surface",
    "container_solids": "garbage",
    "container_liquids": "non_drinkable",
}
FRACTIONS = (0.2, 0.5)  # share of nodes' worth of objects deleted from the observed graph
DRAWS = 2  # seeded (deletion, start) draws per scene and fraction
ROOM_M = 5.0  # grid cell side, metres
JITTER_M = 1.0  # room positions move up to this far from their cell centre
EXTRA_DOOR = 0.3  # chance a grid-neighbour pair off the spanning tree also gets a door
SEED = 12
BOOTSTRAP = 1000
# strategies that call the planner: whose estimates they plan with, and the order's objective
PLANNED = {
    "ceci": ("ceci", Objective.IF_FOUND),
    "ceci_expected": ("ceci", Objective.EXPECTED),
    "last": ("last", Objective.IF_FOUND),
    "previous": ("previous", Objective.EXPECTED),
    "class_prior": ("class_prior", Objective.IF_FOUND),
    "room_context": ("room_context", Objective.IF_FOUND),
}
STRATEGIES = (*PLANNED, "nearest_first", "most_probable_first", "oracle")
GOAL_OVERALL = 0.80  # ceci walks at most this share of nearest-first's distance, overall
ROWS = [
    ("fetch missions: walk vs nearest-room-first, all 12 tasks", f"<= {GOAL_OVERALL:.2f}x"),
    *(
        (f"fetch missions: {c}/{a}, walk vs nearest-first / vs previous model", "< 1x and < 1x")
        for c, a in HEADLINE.items()  # as `rows` makes them
    ),
]


@dataclass(frozen=True)
class Layout:
    """Room positions [R, 3] and doors (pairs of room indices) of one building."""

    positions: np.ndarray
    doors: list[tuple[int, int]]

    def distances(self) -> np.ndarray:
        """float64 [R, R]: shortest-path metres between rooms over the doors."""
        n = len(self.positions)
        if not self.doors:
            return np.zeros((n, n))
        a, b = np.asarray(self.doors).T
        w = np.linalg.norm(self.positions[a] - self.positions[b], axis=1)
        m = csr_matrix((np.concatenate([w, w]), (np.r_[a, b], np.r_[b, a])), shape=(n, n))
        return np.asarray(shortest_path(m, directed=False))


def synthetic_layout(rooms: int, seed: int) -> Layout:
    """Rooms on a grid in a seeded order, a random spanning tree of doors plus extra ones."""
    rng = np.random.default_rng(seed)
    cols = max(1, math.ceil(math.sqrt(rooms)))
    cell = rng.permutation(rooms)  # room i sits in grid cell cell[i]
    centre = np.stack([(cell % cols + 0.5) * ROOM_M, (cell // cols + 0.5) * ROOM_M], axis=1)
    jitter = rng.uniform(-JITTER_M, JITTER_M, size=(rooms, 2))
    positions = np.hstack([centre + jitter, np.zeros((rooms, 1))])  # [R, 3]
    room_at = {int(c): i for i, c in enumerate(cell)}
    grid = nx.Graph()
    grid.add_nodes_from(range(rooms))
    for c, i in room_at.items():
        for nb in ((c + 1) if (c + 1) % cols else None, c + cols):
            if nb is not None and nb in room_at:
                grid.add_edge(i, room_at[nb], weight=float(rng.random()))
    tree = nx.minimum_spanning_tree(grid)
    doors = {tuple(sorted(e)) for e in tree.edges}
    doors |= {tuple(sorted(e)) for e in grid.edges if rng.random() < EXTRA_DOOR}
    return Layout(positions, sorted((int(a), int(b)) for a, b in doors))


def scene_graph(enc: EncodedGraph, layout: Layout, taxonomy: Taxonomy) -> SceneGraph:
    """An encoded graph as a SceneGraph on `layout`: rooms joined by doors, each object at its
    room's position, labelled with its class (or `unknown`)."""
    labels = taxonomy.input_labels
    rooms = room_rows(enc, taxonomy)
    at = {int(r): k for k, r in enumerate(rooms)}
    pos: list[Position] = [(float(x), float(y), float(z)) for x, y, z in layout.positions]
    nodes = [Node(enc.node_ids[0], Layer.BUILDING, "building")]
    edges = []
    for r, k in at.items():
        nodes.append(Node(enc.node_ids[r], Layer.ROOM, "room", pos[k]))
        edges.append(Edge(enc.node_ids[0], enc.node_ids[r]))
    for i in np.flatnonzero(enc.room >= 0).tolist():
        room = int(enc.room[i])
        label = labels[int(enc.labels[i])]
        nodes.append(Node(enc.node_ids[i], Layer.OBJECT, label, pos[at[room]]))
        edges.append(Edge(enc.node_ids[room], enc.node_ids[i]))
    ids = [enc.node_ids[r] for r in rooms]
    edges += [Edge(ids[a], ids[b], Relation.ADJACENT) for a, b in layout.doors]
    return SceneGraph(nodes, edges)


@dataclass
class Observed:
    """One test building seen partially, with every estimator's predictions computed once."""

    scene: int
    fraction: float
    start: int  # index into the building's rooms
    graph: SceneGraph  # the partial graph, on the layout
    rooms: list[str]  # room ids, in layout order
    dist: np.ndarray  # [R, R] metres
    truth: np.ndarray  # [R, A]: the full graph holds a true target
    candidates: np.ndarray  # [R, C]: an object of category c was observed in the room
    success: dict[str, dict[str, dict[str, float]]]  # strategy → object id → {aff: p}
    room_p: dict[str, np.ndarray] = field(default_factory=dict)  # strategy → [R, A] or absent


def _object_dicts(
    enc: EncodedGraph, values: np.ndarray, taxonomy: Taxonomy
) -> dict[str, dict[str, float]]:
    out = {}
    slices = list(taxonomy.output_slices.values())
    affs = [cat.affordances for cat in taxonomy.categories.values()]
    for i in np.flatnonzero(enc.category >= 0).tolist():
        c = int(enc.category[i])
        out[enc.node_ids[i]] = dict(zip(affs[c], values[i, slices[c]].tolist(), strict=True))
    return out


def observe(
    full: EncodedGraph,
    scene: int,
    fraction: float,
    draw: int,
    taxonomy: Taxonomy,
    model: Any,
    previous: ObjectSuccess,
    class_prior: ObjectSuccess,
    room_context: Any = None,
    seed: int = SEED,
    last: Any = None,
) -> Observed:
    """`full` on its seeded layout with `fraction` deleted (draw `draw`), a seeded start room
    and every planned strategy's predictions (`room_context`, `last`: None for none)."""
    rooms_full = room_rows(full, taxonomy)
    layout = synthetic_layout(len(rooms_full), seed * 100_003 + scene)
    part = observed(full, taxonomy, fraction, seed, draw)
    rooms_part = room_rows(part, taxonomy)  # the same rooms, in the same order
    truth_full = room_truth(full)
    candidates = np.zeros((part.num_nodes, len(taxonomy.categories)), dtype=bool)
    obj = np.flatnonzero((part.room >= 0) & (part.category >= 0))
    candidates[part.room[obj], part.category[obj]] = True
    rng = np.random.default_rng([seed, scene, draw, int(fraction * 100)])
    success = {
        "ceci": _object_dicts(part, model.success_graph(part), taxonomy),
        "previous": _object_dicts(part, previous.success_graph(part), taxonomy),
        "class_prior": _object_dicts(part, class_prior.success_graph(part), taxonomy),
    }
    success["room_context"] = success["previous"]
    room_p = {"ceci": model.room_graph(part)[rooms_part]}
    if last is not None:
        success["last"] = _object_dicts(part, last.success_graph(part), taxonomy)
        room_p["last"] = last.room_graph(part)[rooms_part]
    if room_context is not None:
        room_p["room_context"] = room_context.room_graph(part)[rooms_part]
    return Observed(
        scene=scene,
        fraction=fraction,
        start=int(rng.integers(len(rooms_full))),
        graph=scene_graph(part, layout, taxonomy),
        rooms=[part.node_ids[r] for r in rooms_part],
        dist=layout.distances(),
        truth=truth_full[rooms_full],
        candidates=candidates[rooms_part],
        success=success,
        room_p=room_p,
    )


def greedy_nearest(dist: np.ndarray, start: int, pool: Sequence[int] | np.ndarray) -> list[int]:
    """The rooms of `pool` (the start excluded), each time the nearest to where the robot is."""
    rest = {int(r) for r in pool} - {start}
    order, here = [], start
    while rest:
        nxt = min(rest, key=lambda r: (dist[here, r], r))
        order.append(nxt)
        rest.remove(nxt)
        here = nxt
    return order


def complete(order: Sequence[int], dist: np.ndarray, start: int) -> list[int]:
    """`order` (repeats and the start dropped), then the rooms it leaves out, nearest-first."""
    path = [r for r in dict.fromkeys(order) if r != start]
    left = sorted(set(range(len(dist))) - set(path) - {start})
    return path + greedy_nearest(dist, path[-1] if path else start, left)


def walk(order: Sequence[int], obs: Observed, column: int) -> float:
    """Metres walked from the start along `order` (completed nearest-first) until a room
    holding a true target for `column` (inf if none does)."""
    here, total = obs.start, 0.0
    for r in complete(order, obs.dist, obs.start):
        total += float(obs.dist[here, r])
        here = r
        if obs.truth[r, column] > 0:
            return total
    return math.inf


def strategy_order(
    strategy: str, obs: Observed, task: Task, column: int, cat: int, taxonomy: Taxonomy
) -> list[int]:
    """The rooms a strategy visits, in order (the start room excluded)."""
    index = {r: k for k, r in enumerate(obs.rooms)}
    if strategy in PLANNED:
        estimates, objective = PLANNED[strategy]
        room_p = obs.room_p.get(estimates)
        plan = make_plan(
            obs.graph,
            obs.success[estimates],
            task,
            StartNode(obs.rooms[obs.start]),
            taxonomy,
            PlanOptions(max_targets=1, objective=objective),
            room_probabilities=None
            if room_p is None
            else {r: float(room_p[k, column]) for k, r in enumerate(obs.rooms)},
        )
        return [index[v.room] for v in plan.room_order]
    if strategy == "nearest_first":
        return greedy_nearest(obs.dist, obs.start, np.flatnonzero(obs.candidates[:, cat]))
    if strategy == "most_probable_first":
        p = obs.room_p["ceci"][:, column]
        return sorted(range(len(obs.rooms)), key=lambda r: (-p[r], obs.dist[obs.start, r], r))
    if strategy == "oracle":
        hits = np.flatnonzero(obs.truth[:, column] > 0)
        return [int(min(hits, key=lambda r: (obs.dist[obs.start, r], r)))]
    raise ValueError(f"unknown strategy {strategy!r}")


@dataclass
class Missions:
    """Distances per (task, strategy), one per mission, with each mission's scene."""

    distance: dict[str, dict[str, list[float]]]
    scene: dict[str, list[int]]
    left_out: dict[str, dict[str, int]]


def run_missions(observations: Sequence[Observed], taxonomy: Taxonomy) -> Missions:
    """Every (category, affordance) task on every observed building."""
    slices = list(taxonomy.output_slices.values())
    distance: dict[str, dict[str, list[float]]] = {}
    scene: dict[str, list[int]] = {}
    left_out: dict[str, dict[str, int]] = {}
    for c, (name, cat) in enumerate(taxonomy.categories.items()):
        for j, aff in enumerate(cat.affordances):
            key = f"{name}/{aff}"
            column = slices[c].start + j
            task = Task(name, aff)
            distance[key] = {s: [] for s in STRATEGIES}
            scene[key] = []
            left_out[key] = {"no_target": 0, "target_in_start_room": 0}
            for obs in observations:
                if not obs.truth[:, column].any():
                    left_out[key]["no_target"] += 1
                    continue
                if obs.truth[obs.start, column] > 0:
                    left_out[key]["target_in_start_room"] += 1
                    continue
                for s in STRATEGIES:
                    if s in PLANNED and PLANNED[s][0] not in obs.success:
                        continue  # no such model in this run (`last`)
                    order = strategy_order(s, obs, task, column, c, taxonomy)
                    distance[key][s].append(walk(order, obs, column))
                scene[key].append(obs.scene)
    return Missions(distance, scene, left_out)


def _means(d: np.ndarray, scene: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Mean distance [B] under scene weights [B, S], from per-mission d [M]."""
    per_scene = np.bincount(scene, weights=d, minlength=weights.shape[1])  # [S]
    count = np.bincount(scene, minlength=weights.shape[1]).astype(np.float64)  # [S]
    with np.errstate(invalid="ignore", divide="ignore"):
        return (weights @ per_scene) / (weights @ count)


def summarize(
    missions: Missions,
    scenes: int,
    tasks: Sequence[str] | None = None,
    seed: int = SEED,
    strategies: Sequence[str] = STRATEGIES,
) -> dict[str, Any]:
    """Mean metres per strategy and ratios to nearest-first, previous and last, with 95%
    scene-bootstrap intervals, over the missions of `tasks` (default: all) pooled."""
    from model.evaluation.scores import bootstrap_weights, interval

    keys = [k for k in (tasks if tasks is not None else missions.distance) if k in missions.scene]
    weights = bootstrap_weights(scenes, BOOTSTRAP, seed)
    none = [np.zeros(0)]
    scene = np.concatenate([np.asarray(missions.scene[k]) for k in keys] or none).astype(np.int64)
    d = {
        s: np.concatenate([np.asarray(missions.distance[k].get(s, [])) for k in keys] or none)
        for s in strategies
    }
    out: dict[str, Any] = {"missions": int(scene.size), "mean_m": {}, "ratio": {}}
    if scene.size == 0:
        return out
    run = [s for s in strategies if d[s].size == scene.size]  # `last` only when it ran
    draws = {s: _means(d[s], scene, weights) for s in run}
    for s in run:
        lo, hi = interval(draws[s])
        out["mean_m"][s] = {"mean": float(d[s].mean()), "low": lo, "high": hi}
    for ref in ("nearest_first", "previous", "last"):
        if ref not in run:
            continue
        out["ratio"][f"vs_{ref}"] = {}
        for s in run:
            lo, hi = interval(draws[s] / draws[ref])
            point = float(d[s].mean() / d[ref].mean()) if d[ref].mean() > 0 else float("nan")
            out["ratio"][f"vs_{ref}"][s] = {"ratio": point, "low": lo, "high": hi}
    return out


def run(
    draws: int = DRAWS,
    fractions: Sequence[float] = FRACTIONS,
    data: Path | None = None,
    model_path: Path | None = None,
    previous_path: Path | None = None,
    last_path: Path | None = None,
) -> dict[str, Any]:
    """Every mission on the observed test buildings, summarized; FileNotFoundError without the
    HM3D data. `last_path` defaults to the last shipped v2 when it is not the evaluated file."""
    from model.data.dataset import DatasetConfig, build_dataset
    from model.evaluation.object_baselines import ClassPrior
    from model.evaluation.room_baselines import RoomContextRooms
    from model.evaluation.success_estimators import DistributionSuccess, checkpoint_estimator
    from model.evaluation.truth import full_graphs
    from model.nn.predictor import Predictor
    from model.paths import DEFAULT_CHECKPOINT, V1_CHECKPOINT, data_dir, last_checkpoint
    from model.taxonomy.taxonomy import load_taxonomy

    root = data_dir(data)
    if root is None or not (root / "hm3dsem" / "HM3DSem-v0.2.zip").is_file():
        raise FileNotFoundError("no HM3D data (../shared/data or CECI_DATA_DIR)")
    t0 = time.perf_counter()
    tax = load_taxonomy()
    ds = build_dataset(root, DatasetConfig(augmentations=0), taxonomy=tax)
    model_file = model_path or DEFAULT_CHECKPOINT
    prev_file = previous_path or (V1_CHECKPOINT if V1_CHECKPOINT.is_file() else DEFAULT_CHECKPOINT)
    model = checkpoint_estimator(Predictor.from_checkpoint(model_file, taxonomy=tax))
    previous = DistributionSuccess(Predictor.from_checkpoint(prev_file, taxonomy=tax))
    last_file = last_path or last_checkpoint(model_file)
    last = (
        checkpoint_estimator(Predictor.from_checkpoint(last_file, taxonomy=tax))
        if last_file is not None
        else None
    )
    prior = ClassPrior.fit(ds.train, tax)
    room_context = RoomContextRooms.fit(full_graphs(ds.train), tax)
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    observations = [
        observe(g, s, f, k, tax, model, previous, prior, room_context, last=last)
        for s, g in enumerate(ds.test)
        for f in fractions
        for k in range(draws)
    ]
    predict_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    missions = run_missions(observations, tax)
    plan_s = time.perf_counter() - t0
    scenes = len(ds.test)
    headline = [f"{c}/{a}" for c, a in HEADLINE.items()]
    return {
        "model": str(model_file.name),
        "estimator": type(model).__name__,
        "previous": str(prev_file.name),
        "last": None if last_file is None else str(last_file.name),
        "scenes": scenes,
        "fractions": list(fractions),
        "draws": draws,
        "seed": SEED,
        "layout": {"room_m": ROOM_M, "jitter_m": JITTER_M, "extra_door": EXTRA_DOOR},
        "overall": summarize(missions, scenes),
        "headline_overall": summarize(missions, scenes, headline),
        "tasks": {k: summarize(missions, scenes, [k]) for k in missions.distance},
        "left_out": missions.left_out,
        "headline": headline,
        "seconds": {"load": load_s, "predict": predict_s, "missions": plan_s},
    }


def rows(result: Mapping[str, Any]) -> list[tuple[str, str, str, bool, dict[str, Any]]]:
    """(what, goal, measured, met, details) rows for `bench.run_all`."""
    overall = result["overall"]["ratio"]["vs_nearest_first"]["ceci"]
    out = [
        (
            *ROWS[0],
            f"{overall['ratio']:.3f}x [{overall['low']:.3f}, {overall['high']:.3f}]"
            f" over {result['overall']['missions']} missions",
            overall["ratio"] <= GOAL_OVERALL,
            {"overall": result["overall"], "seconds": result["seconds"]},
        )
    ]
    for key in result["headline"]:
        t = result["tasks"][key]
        near = t["ratio"]["vs_nearest_first"]["ceci"]
        prev = t["ratio"]["vs_previous"]["ceci"]
        out.append(
            (
                f"fetch missions: {key}, walk vs nearest-first / vs previous model",
                "< 1x and < 1x",
                f"{near['ratio']:.3f}x / {prev['ratio']:.3f}x ({t['missions']} missions)",
                near["ratio"] < 1.0 and prev["ratio"] < 1.0,
                {"task": t, "left_out": result["left_out"][key]},
            )
        )
    return out


def format_summary(result: Mapping[str, Any]) -> str:
    """A text table: mean metres per strategy, per headline task and overall."""
    ran = [s for s in STRATEGIES if s in result["overall"]["mean_m"]]
    header = ["task", "missions", *ran]
    lines = ["  ".join(header)]
    for key, t in [("all tasks", result["overall"])] + [
        (k, result["tasks"][k]) for k in result["headline"]
    ]:
        cells = [key, str(t["missions"])]
        cells += [f"{t['mean_m'][s]['mean']:.2f}" for s in ran] if t["mean_m"] else []
        lines.append("  ".join(cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Simulated fetch missions on the HM3D test scenes.")
    p.add_argument("--draws", type=int, default=DRAWS)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    try:
        result = run(draws=args.draws)
    except FileNotFoundError as exc:
        print(f"skipped: {exc}")
        return 0
    print(format_summary(result))
    if args.out is not None:
        args.out.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
