"""Fetch missions when some objects are known (`make bench`; `python -m bench.fetch_inspection`):
the missions of `bench.fetch_missions` (same buildings, layouts, deletions and starts) in two
more conditions, each beside today's (no object known):

- named: 30% of the observed objects carry their raw name, so the labelled ones among them are
  known (their own estimate is their annotation; a network that reads evidence also moves the
  others);
- inspection: the robot inspects the candidates of each room it enters (the start room first),
  reports their truth as observations, and replans from where it stands.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench.fetch_missions import (
    DRAWS,
    FRACTIONS,
    HEADLINE,
    SEED,
    Missions,
    Observed,
    _object_dicts,
    greedy_nearest,
    observe,
    strategy_order,
    summarize,
    walk,
)
from model.data.encoding import EncodedGraph
from model.evaluation.revealed import reveal_rng, revealed_outcomes
from model.evaluation.truth import object_truth, observed, room_rows
from model.nn.evidence import KnownOutcomes
from model.taxonomy.taxonomy import Taxonomy
from planner import Objective, PlanOptions, StartNode, Task, make_plan

NAMED = 0.3  # share of the observed objects that carry their raw name
GOAL_NAMED, GOAL_NAMED_CHAIR, GOAL_INSPECTION = 0.70, 0.85, 0.65
KNOWING = ("ceci", "last")  # the checkpoints run in the new conditions
STATIC = (*KNOWING, "nearest_first")
INSPECTION_DRAWS = 1  # replanning is the costly part: the first draw of each deletion only
# the inspection condition's strategies: replanning, and the same missions planned once
INSPECTED = ("ceci", "ceci_without_inspection", "nearest_first")
CHAIR_TASK = "chair/dragged"
ROWS = [
    (
        f"fetch missions, {NAMED:.0%} named: walk vs nearest-first, all tasks",
        f"<= {GOAL_NAMED:.2f}x",
    ),
    (
        f"fetch missions, {NAMED:.0%} named: {CHAIR_TASK} vs nearest-first",
        f"<= {GOAL_NAMED_CHAIR:.2f}x",
    ),
    (
        "fetch missions with inspection and replanning: walk vs nearest-first, all tasks",
        f"<= {GOAL_INSPECTION:.2f}x",
    ),
]


def knowing_estimates(
    predictor: Any, enc: EncodedGraph, outcomes: KnownOutcomes
) -> tuple[np.ndarray, np.ndarray]:
    """float64 [N, A] success and rooms of `predictor` knowing `outcomes` (bool [N, A] each): a
    known object's success is its outcome, and its room holds a known afforder surely."""
    est = predictor.forward_all(enc, outcomes=outcomes)
    success = np.where(outcomes.known, outcomes.afforded.astype(np.float64), est.success)
    rooms = est.rooms.copy()
    inside = np.flatnonzero((enc.room >= 0) & outcomes.afforded.any(axis=1))
    np.maximum.at(rooms, enc.room[inside], outcomes.afforded[inside].astype(np.float64))
    return success, rooms


def with_known(
    obs: Observed,
    estimates: Mapping[str, tuple[np.ndarray, np.ndarray]],
    part: EncodedGraph,
    taxonomy: Taxonomy,
) -> Observed:
    """`obs` planned with other success and room estimates (name → ([N, A], [N, A]))."""
    rows = room_rows(part, taxonomy)
    success = dict(obs.success)
    room_p = dict(obs.room_p)
    for name, (s, r) in estimates.items():
        success[name] = _object_dicts(part, s, taxonomy)
        room_p[name] = r[rows]
    return dataclasses.replace(obs, success=success, room_p=room_p)


def inspect(
    part: EncodedGraph, room_row: int, cat: int, taxonomy: Taxonomy, into: KnownOutcomes
) -> list[int]:
    """Make the labelled candidates (category `cat`) of room row `room_row` known (in place);
    the object rows inspected."""
    sl = list(taxonomy.output_slices.values())[cat]
    y = object_truth(part) > 0
    assert part.has_target is not None
    rows = np.flatnonzero((part.room == room_row) & (part.category == cat) & part.has_target)
    into.known[rows, sl] = True
    into.afforded[rows, sl] = y[rows, sl]
    return rows.tolist()


def replan_walk(
    obs: Observed,
    part: EncodedGraph,
    predictor: Any,
    task: Task,
    column: int,
    cat: int,
    taxonomy: Taxonomy,
) -> tuple[float, int]:
    """Metres walked until a room holding a true target (inf if none), replanning after each
    room with its inspected candidates as observations; and the plans made."""
    rows = room_rows(part, taxonomy)
    index = {r: k for k, r in enumerate(obs.rooms)}
    outcomes = KnownOutcomes.none(part.num_nodes, taxonomy.num_outputs)
    here, total, plans = obs.start, 0.0, 0
    visited = {here}
    inspect(part, int(rows[here]), cat, taxonomy, outcomes)
    while len(visited) < len(obs.rooms):
        success, rooms = knowing_estimates(predictor, part, outcomes)
        ruled_out = frozenset(
            part.node_ids[i]
            for i in np.flatnonzero(outcomes.known[:, column] & ~outcomes.afforded[:, column])
        )
        plan = make_plan(
            obs.graph,
            _object_dicts(part, success, taxonomy),
            task,
            StartNode(obs.rooms[here]),
            taxonomy,
            PlanOptions(
                max_targets=1,
                objective=Objective.IF_FOUND,
                visited=frozenset(obs.rooms[k] for k in visited),
                excluded=ruled_out,
            ),
            room_probabilities={r: float(rooms[rows[k], column]) for k, r in enumerate(obs.rooms)},
        )
        plans += 1
        order = [index[v.room] for v in plan.room_order if index[v.room] not in visited]
        if not order:  # nothing left worth a visit: the rest nearest-first
            order = greedy_nearest(
                obs.dist, here, [k for k in range(len(obs.rooms)) if k not in visited]
            )
        nxt = order[0]
        total += float(obs.dist[here, nxt])
        here = nxt
        if obs.truth[nxt, column] > 0:
            return total, plans
        visited.add(nxt)
        inspect(part, int(rows[nxt]), cat, taxonomy, outcomes)
    return math.inf, plans


CONDITIONS = ("today", "named", "inspection")


def run_conditions(
    tests: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    predictors: Mapping[str, Any],
    prior: Any,
    fractions: Sequence[float],
    draws: int,
    seed: int = SEED,
) -> tuple[dict[str, Missions], dict[str, int]]:
    """Every (category, affordance) mission in each condition: walks per strategy."""
    from model.evaluation.success_estimators import checkpoint_estimator

    model = checkpoint_estimator(predictors["ceci"])
    last = checkpoint_estimator(predictors["last"]) if "last" in predictors else None
    slices = list(taxonomy.output_slices.values())
    missions = {c: Missions({}, {}, {}) for c in CONDITIONS}
    counts = {"plans": 0}
    for s, full in enumerate(tests):
        for f in fractions:
            for k in range(draws):
                obs = observe(full, s, f, k, taxonomy, model, model, prior, last=last, seed=seed)
                part = observed(full, taxonomy, f, seed, k)
                named, _ = revealed_outcomes(
                    part, taxonomy, NAMED, reveal_rng(seed, part.scene_id, NAMED, k)
                )
                est = {n: knowing_estimates(p, part, named) for n, p in predictors.items()}
                prior_s = np.where(
                    named.known, named.afforded.astype(np.float64), prior.success_graph(part)
                )
                obs_named = with_known(obs, est, part, taxonomy)
                obs_named.success["class_prior"] = _object_dicts(part, prior_s, taxonomy)
                for c, (name, cat) in enumerate(taxonomy.categories.items()):
                    for j, aff in enumerate(cat.affordances):
                        key, column, task = f"{name}/{aff}", slices[c].start + j, Task(name, aff)
                        if not obs.truth[:, column].any() or obs.truth[obs.start, column] > 0:
                            continue
                        for cond, o in (("today", obs), ("named", obs_named)):
                            m = missions[cond]
                            m.distance.setdefault(key, {st: [] for st in STATIC})
                            m.scene.setdefault(key, []).append(s)
                            for st in STATIC:
                                if st == "last" and last is None:
                                    continue
                                order = strategy_order(st, o, task, column, c, taxonomy)
                                m.distance[key][st].append(walk(order, o, column))
                        if k >= INSPECTION_DRAWS:
                            continue
                        m = missions["inspection"]
                        m.distance.setdefault(key, {st: [] for st in INSPECTED})
                        m.scene.setdefault(key, []).append(s)
                        today = missions["today"].distance[key]
                        m.distance[key]["nearest_first"].append(today["nearest_first"][-1])
                        m.distance[key]["ceci_without_inspection"].append(today["ceci"][-1])
                        d, plans = replan_walk(
                            obs, part, predictors["ceci"], task, column, c, taxonomy
                        )
                        m.distance[key]["ceci"].append(d)
                        counts["plans"] += plans
    return missions, counts


def run(
    draws: int = DRAWS,
    fractions: Sequence[float] = FRACTIONS,
    data: Path | None = None,
    model_path: Path | None = None,
    last_path: Path | None = None,
) -> dict[str, Any]:
    """The missions in every condition, summarized; FileNotFoundError without the HM3D data.
    `last_path` defaults to the last shipped v2 when it is not the evaluated file."""
    from model.data.dataset import DatasetConfig, build_dataset
    from model.evaluation.object_baselines import ClassPrior
    from model.nn.predictor import Predictor, set_torch_threads
    from model.paths import DEFAULT_CHECKPOINT, data_dir, last_checkpoint
    from model.taxonomy.taxonomy import load_taxonomy

    root = data_dir(data)
    if root is None or not (root / "hm3dsem" / "HM3DSem-v0.2.zip").is_file():
        raise FileNotFoundError("no HM3D data (../shared/data or CECI_DATA_DIR)")
    t0 = time.perf_counter()
    set_torch_threads(1)  # as served (CECI_TORCH_THREADS): small graphs, no thread contention
    tax = load_taxonomy()
    ds = build_dataset(root, DatasetConfig(augmentations=0), taxonomy=tax)
    model_file = model_path or DEFAULT_CHECKPOINT
    predictors = {"ceci": Predictor.from_checkpoint(model_file, taxonomy=tax)}
    last_file = last_path or last_checkpoint(model_file)
    if last_file is not None:
        predictors["last"] = Predictor.from_checkpoint(last_file, taxonomy=tax)
    prior = ClassPrior.fit(ds.train, tax)
    missions, counts = run_conditions(ds.test, tax, predictors, prior, fractions, draws)
    scenes = len(ds.test)
    return {
        "model": model_file.name,
        "last": None if last_file is None else last_file.name,
        "named_share": NAMED,
        "fractions": list(fractions),
        "draws": draws,
        "scenes": scenes,
        "inspection_draws": INSPECTION_DRAWS,
        "plans_in_inspection": counts["plans"],
        "conditions": {
            c: {
                "overall": summarize_any(m, scenes),
                "chair_dragged": summarize_any(m, scenes, [CHAIR_TASK]),
                "headline": {
                    f"{a}/{b}": summarize_any(m, scenes, [f"{a}/{b}"]) for a, b in HEADLINE.items()
                },
            }
            for c, m in missions.items()
        },
        "seconds": time.perf_counter() - t0,
    }


def summarize_any(m: Missions, scenes: int, tasks: Sequence[str] | None = None) -> dict[str, Any]:
    """`fetch_missions.summarize` over the strategies this condition ran."""
    ran = list(next(iter(m.distance.values())).keys()) if m.distance else []
    return summarize(m, scenes, tasks, strategies=ran)


def rows(result: Mapping[str, Any]) -> list[tuple[str, str, str, bool, dict[str, Any]]]:
    """(what, goal, measured, met, details) rows for `bench.run_all`."""
    conds = result["conditions"]

    def ratio(cond: str, part: str, strategy: str = "ceci") -> dict[str, float]:
        r: dict[str, float] = conds[cond][part]["ratio"]["vs_nearest_first"][strategy]
        return r

    def shown(cond: str, part: str) -> str:
        entry = conds[cond][part]
        cells = [(st, entry) for st in entry["mean_m"] if st != "nearest_first"]
        if cond != "today":  # the same missions with no object known
            cells += [(f"today {st}", conds["today"][part]) for st in KNOWING]
        text = []
        for label, e in cells:
            st = label.removeprefix("today ")
            if st in e["mean_m"]:
                r = e["ratio"]["vs_nearest_first"][st]
                text.append(f"{label} {r['ratio']:.3f}x [{r['low']:.3f}, {r['high']:.3f}]")
        return "; ".join(text) + f" ({entry['missions']} missions)"

    named, chair = ratio("named", "overall"), ratio("named", "chair_dragged")
    inspection = ratio("inspection", "overall")
    measured = [
        (shown("named", "overall"), named["ratio"] <= GOAL_NAMED, conds["named"]["overall"]),
        (
            shown("named", "chair_dragged"),
            chair["ratio"] <= GOAL_NAMED_CHAIR,
            conds["named"]["chair_dragged"],
        ),
        (
            shown("inspection", "overall"),
            inspection["ratio"] <= GOAL_INSPECTION,
            conds["inspection"]["overall"] | {"plans": result["plans_in_inspection"]},
        ),
    ]
    return [
        (what, goal, m, met, d) for (what, goal), (m, met, d) in zip(ROWS, measured, strict=True)
    ]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Fetch missions with named and inspected objects.")
    p.add_argument("--draws", type=int, default=DRAWS)
    p.add_argument("--model-path", type=Path, default=None)
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    try:
        result = run(draws=args.draws, model_path=args.model_path)
    except FileNotFoundError as exc:
        print(f"skipped: {exc}")
        return 0
    for what, goal, measured, met, _ in rows(result):
        print(f"{'met ' if met else 'MISS'} {what}: {measured} (goal {goal})")
    if args.out is not None:
        from model.files import write_atomic

        write_atomic(args.out, json.dumps(result, indent=2) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
