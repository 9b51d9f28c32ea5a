"""Candidate objects for a task: objects of its category, with their affordance probability."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from model.graph.errors import Problem
from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy
from planner.errors import AffordanceError
from planner.room_probability import is_probability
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
    """Every object of `task.category` (class resolved as the model does), in graph order, with
    p = affordances[id][task.affordance]. Raises AffordanceError naming missing or extra nodes."""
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
            why = (
                f"object {node.id!r} (class {cls}, category {cat.name}) has no affordance "
                f"estimate; expected {{affordance: probability}} over {list(cat.affordances)}"
            )
            problems.append(Problem(loc, why))
            continue
        if not isinstance(entry, Mapping) or task.affordance not in entry:
            problems.append(Problem(loc, f"has no probability for affordance {task.affordance!r}"))
            continue
        p = entry[task.affordance]
        if not is_probability(p):
            problems.append(
                Problem((*loc, task.affordance), f"probability {p!r} is not a number in [0, 1]")
            )
            continue
        out.append(Candidate(node.id, graph.room_of(node.id), float(p)))
    if problems:
        raise AffordanceError(problems)
    return out
