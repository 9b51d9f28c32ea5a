"""Candidate objects for a task: objects of the task's category, with their affordance probability.

An object's class is resolved as the model resolves it (`RawMapping.resolve_object`):
its label through the taxonomy and raw mapping, else its raw label. It is a candidate when that
class belongs to the task's category. The model outputs a distribution for every such object, so
a candidate missing from the affordance mapping (or an entry for a node the graph lacks) means
the mapping belongs to another graph: that is an `AffordanceError` naming every such node.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy
from planner.errors import AffordanceError, Problem
from planner.task import Task


@dataclass(frozen=True, slots=True)
class Candidate:
    """An object of the task's category, its room (None: in no room) and probability p."""

    id: str
    room: str | None
    probability: float


def find_candidates(
    graph: SceneGraph,
    affordances: Mapping[str, Mapping[str, float]],
    task: Task,
    taxonomy: Taxonomy,
    mapping: RawMapping,
) -> list[Candidate]:
    """Every object of `task.category`, in graph order, with p = affordances[id][task.affordance]."""
    problems: list[Problem] = []
    if not isinstance(affordances, Mapping):
        raise AffordanceError(
            [Problem(("affordances",), "must map node id → {affordance: probability}")]
        )
    for node_id in affordances:
        if node_id not in graph:
            problems.append(Problem(("affordances", str(node_id)), "node is not in the graph"))
    out: list[Candidate] = []
    for node in graph.nodes_in(Layer.OBJECT):
        cls, _ = mapping.resolve_object(node.label, node.raw_label)  # cached in the mapping
        cat = taxonomy.category_of(cls) if cls is not None else None
        if cat is None or cat.name != task.category:
            continue
        loc = ("affordances", node.id)
        entry = affordances.get(node.id)
        if entry is None:
            problems.append(
                Problem(
                    loc,
                    f"object {node.id!r} (class {cls}, category {cat.name}) has no affordance "
                    f"estimate; expected {{affordance: probability}} over {list(cat.affordances)}",
                )
            )
            continue
        if not isinstance(entry, Mapping) or task.affordance not in entry:
            problems.append(Problem(loc, f"has no probability for affordance {task.affordance!r}"))
            continue
        p = entry[task.affordance]
        if (
            not isinstance(p, int | float)
            or isinstance(p, bool)
            or not math.isfinite(p)
            or not 0.0 <= p <= 1.0
        ):
            problems.append(
                Problem((*loc, task.affordance), f"probability {p!r} is not a number in [0, 1]")
            )
            continue
        out.append(Candidate(node.id, graph.room_of(node.id), float(p)))
    if problems:
        raise AffordanceError(problems)
    return out
