"""make_plan: targets and the expected-cost-optimal room visit order for one task.

Candidates (`planner.candidates`) less excluded, visited and improbable ones get a travel cost c
(`planner.travel_cost`; unreachable ones go to `Plan.unreachable`); targets are ranked by
score = p / (1 + cost_weight·c) (`planner.ranking`). Rooms with P_r > 0 (given, conditioned by
`planner.room_probability`, else the independence product of their candidates) are ordered to
minimize `options.objective` (`planner.visit_order`). Work bounds: `planner.limits`. Candidates
and rooms are taken in id order, so the input order never decides the answer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Annotated, Any

import numpy as np
from pydantic import Field, Strict, TypeAdapter, ValidationError
from typing_extensions import TypedDict

from model.graph.errors import Problem
from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy
from planner.candidates import Candidate, find_candidates
from planner.errors import OptionsError, PlannerError, StartError
from planner.limits import WorkBudget, check_order_rooms, check_path_work
from planner.ranking import DEFAULT_COST_WEIGHT, Target, rank_targets
from planner.room_probability import (
    RoomSource,
    after_failures,
    check_room_probabilities,
    independence_product,
)
from planner.task import Task, parse_task
from planner.travel_cost import CostMode, StartNode, StartPosition, TravelCosts
from planner.visit_order.exact import solve_exact
from planner.visit_order.heuristic import solve_heuristic
from planner.visit_order.problem import (
    Objective,
    SolveMethod,
    VisitProblem,
    arrival_costs,
    expected_cost,
    expected_cost_if_found,
    legs,
)

# Largest room count the exact solver accepts (2^16 · 16 states).
MAX_EXACT_ROOMS = 16


# The option constraints, declared once: `PlanOptions` checks them (strictly: no bools or numeric
# strings), and the service's request model is built from the same types.
MaxTargets = Annotated[int, Field(ge=1, description="Ranked targets returned.")]
MinProbability = Annotated[
    float,
    Field(
        ge=0.0,
        le=1.0,
        allow_inf_nan=False,
        description="Objects whose task probability is below this are not candidates.",
    ),
]
CostWeight = Annotated[
    float,
    Field(
        ge=0.0,
        allow_inf_nan=False,
        description="w in score = p / (1 + w·travel_cost); travel cost is in metres when the "
        "graph has positions.",
    ),
]
ExactMaxRooms = Annotated[int, Field(ge=0, le=MAX_EXACT_ROOMS)]
NodeIds = frozenset[Annotated[str, Strict()]]


class _OptionValues(TypedDict):
    max_targets: Annotated[MaxTargets, Strict()]
    min_probability: Annotated[MinProbability, Strict()]
    cost_weight: Annotated[CostWeight, Strict()]
    visited: NodeIds
    excluded: NodeIds
    exact_max_rooms: Annotated[ExactMaxRooms, Strict()]
    include_unobserved: Annotated[bool, Strict()]
    objective: Objective


_OPTION_VALUES = TypeAdapter(_OptionValues)


@dataclass(frozen=True, slots=True)
class PlanOptions:
    """Planning options; ranges are checked on construction (`OptionsError`)."""

    max_targets: int = 5  # targets to return, ≥ 1
    min_probability: float = 0.0  # candidates with p below this are ignored, in [0, 1]
    cost_weight: float = DEFAULT_COST_WEIGHT  # w in score = p / (1 + w·c), ≥ 0, per cost unit
    visited: frozenset[str] = frozenset()  # room ids searched without success
    excluded: frozenset[str] = frozenset()  # object, place or room ids not to target
    exact_max_rooms: int = 12  # exact solver up to this many rooms, heuristic beyond; 0..16
    # with room probabilities: also order rooms where no candidate has been observed
    include_unobserved: bool = True
    # what the room order minimizes: the cost until success given one room succeeds, or E
    objective: Objective = Objective.IF_FOUND

    def __post_init__(self) -> None:
        try:
            values = _OPTION_VALUES.validate_python(
                {name: getattr(self, name) for name in _OptionValues.__annotations__}
            )
        except ValidationError as exc:
            raise OptionsError(
                Problem(("options", *(str(p) for p in e["loc"][:1])), e["msg"])
                for e in exc.errors()
            ) from exc
        object.__setattr__(self, "visited", values["visited"])
        object.__setattr__(self, "excluded", values["excluded"])
        object.__setattr__(self, "objective", values["objective"])

    def check_against(self, graph: SceneGraph) -> None:
        """Raise `OptionsError` if visited/excluded name unknown nodes or visited non-rooms."""
        problems: list[Problem] = []
        for name, ids in (("visited", self.visited), ("excluded", self.excluded)):
            for i in sorted(ids):
                if i not in graph:
                    problems.append(Problem(("options", name, i), "node is not in the graph"))
                elif name == "visited" and (layer := graph.node(i).layer) is not Layer.ROOM:
                    why = f"is in the {layer.value} layer; visited must list room ids"
                    problems.append(Problem(("options", name, i), why))
        if problems:
            raise OptionsError(problems)


@dataclass(frozen=True, slots=True)
class RoomVisit:
    """One room of the visit order: its success probability, cost on arrival, `path` from the
    previous stop (both ends included) and its observed candidates."""

    room: str
    probability: float
    arrival_cost: float
    path: tuple[str, ...] = ()
    observed_candidates: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "path": list(self.path)}


@dataclass(frozen=True, slots=True)
class Unreachable:
    """A candidate that cannot be reached from the start, and why."""

    id: str
    room: str | None
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True, slots=True)
class Plan:
    """The planner's answer. `to_dict()` is the JSON form the service returns."""

    task: Task
    targets: tuple[Target, ...]
    room_order: tuple[RoomVisit, ...]
    expected_cost: float
    success_probability: float
    method: SolveMethod
    # E_found of the order: the expected cost until success given one room succeeds (None
    # where no room can); `objective` says which of the two the order minimizes
    expected_cost_if_found: float | None = None
    objective: Objective = Objective.IF_FOUND
    warnings: tuple[str, ...] = ()
    unreachable: tuple[Unreachable, ...] = ()
    cost_mode: CostMode = CostMode.STRAIGHT_LINE
    start_node: str | None = field(default=None)  # the node the start attached to, if any
    room_source: RoomSource = RoomSource.INDEPENDENCE_PRODUCT  # where P_r came from

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task.to_dict(),
            "targets": [t.to_dict() for t in self.targets],
            "room_order": [r.to_dict() for r in self.room_order],
            "expected_cost": self.expected_cost,
            "expected_cost_if_found": self.expected_cost_if_found,
            "objective": self.objective.value,
            "success_probability": self.success_probability,
            "method": self.method.value,
            "room_probabilities": self.room_source.value,
            "warnings": list(self.warnings),
            "unreachable": [u.to_dict() for u in self.unreachable],
        }


def _is_excluded(graph: SceneGraph, node_id: str, excluded: frozenset[str]) -> bool:
    cur: str | None = node_id
    while cur is not None:
        if cur in excluded:
            return True
        cur = graph.parent(cur)
    return False


def make_plan(
    graph: SceneGraph,
    affordances: Mapping[str, Mapping[str, float]],
    task: Task,
    start: StartPosition | StartNode,
    taxonomy: Taxonomy,
    options: PlanOptions | None = None,
    mapping: RawMapping | None = None,
    room_probabilities: Mapping[str, float] | None = None,
    budget: WorkBudget | None = None,
) -> Plan:
    """Plan one task (steps: the module docstring). Raises PlannerError subclasses on bad input
    (PlanTooLargeError over the work limits), WorkCancelled when `budget` stops it."""
    opts = options if options is not None else PlanOptions()
    opts.check_against(graph)
    given = (
        check_room_probabilities(graph, room_probabilities)
        if room_probabilities is not None
        else None
    )
    parse_task({"category": task.category, "affordance": task.affordance}, taxonomy)  # validates
    raw_mapping = mapping if mapping is not None else load_raw_mapping(taxonomy=taxonomy)
    candidates = find_candidates(graph, affordances, task, taxonomy, raw_mapping)
    travel = TravelCosts(graph, budget)
    start_costs, start_node = travel.from_start(start)
    warnings = list(travel.warnings)

    eligible: list[Candidate] = sorted(
        (
            c
            for c in candidates
            if not _is_excluded(graph, c.id, opts.excluded)
            and c.room not in opts.visited
            and c.probability >= opts.min_probability
        ),
        key=lambda c: c.id,
    )
    if not candidates:
        warnings.append(f"the graph has no object of category {task.category!r}")
    elif not eligible:
        warnings.append(
            f"none of the {len(candidates)} {task.category} object(s) remains after "
            "visited, excluded and min_probability"
        )

    reachable: list[tuple[str, str, float, float]] = []
    unreachable: list[Unreachable] = []
    unmeasured: list[str] = []
    for c in eligible:
        access, leg, measured = travel.object_access(c.id)
        if c.room is None or access is None:
            unreachable.append(Unreachable(c.id, None, "the object lies in no room"))
            continue
        cost = start_costs.get(access, math.inf) + leg
        if not math.isfinite(cost) or c.room not in start_costs:
            where = f"start node {start_node!r}" if start_node is not None else "the start"
            unreachable.append(
                Unreachable(c.id, c.room, f"no path from {where} to room {c.room!r}")
            )
            continue
        if not measured:
            unmeasured.append(c.id)
        reachable.append((c.id, c.room, c.probability, cost))
    if unreachable:
        warnings.append(
            f"{len(unreachable)} candidate(s) cannot be reached: "
            + ", ".join(repr(u.id) for u in unreachable[:8])
            + (" ..." if len(unreachable) > 8 else "")
        )
    if unmeasured:
        warnings.append(
            f"{len(unmeasured)} candidate(s) have no position; their travel cost is that of "
            "their room or place: " + ", ".join(repr(i) for i in unmeasured[:8])
        )
    if eligible and not reachable and any(u.room is not None for u in unreachable):
        name = start_node if start_node is not None else "the start position"
        raise StartError(
            f"no candidate room is reachable from {name!r}: "
            + "; ".join(f"{u.id}: {u.reason}" for u in unreachable[:8]),
            start_node,
            field="position" if isinstance(start, StartPosition) else "node",
        )

    targets = rank_targets(reachable, opts.cost_weight, opts.max_targets, opts.min_probability)

    observed: dict[str, list[float]] = {}  # room → p of its reachable, eligible candidates
    for _, room, p, _ in reachable:
        observed.setdefault(room, []).append(p)
    if given is None:
        source = RoomSource.INDEPENDENCE_PRODUCT
        room_p = {room: independence_product(ps) for room, ps in observed.items()}
        if observed:
            warnings.append(
                "no room-level estimates: each room's success probability is the independence "
                "product 1 - Π(1 - p_i) of its observed candidates (rooms without one are not "
                "ordered)"
            )
    else:
        source = RoomSource.MODEL
        room_p = _model_rooms(graph, given, observed, candidates, start_costs, opts, warnings)
    rooms = sorted(r for r, pr in room_p.items() if pr > 0.0)
    check_order_rooms(len(rooms))
    if travel.nav_size != (0, 0):
        check_path_work(len(rooms), *travel.nav_size)
    problem = VisitProblem(
        success=np.asarray([room_p[r] for r in rooms], dtype=np.float64),
        start_cost=np.asarray([start_costs[r] for r in rooms], dtype=np.float64),
        dist=travel.between_rooms(rooms),
        objective=opts.objective,
    )
    reach = float(problem.start_cost.max(initial=0.0)) + float(problem.dist.max(initial=0.0))
    if not math.isfinite(reach * (len(rooms) + 1)):  # arrival costs sum up to n legs
        raise PlannerError(
            "travel costs this large (coordinates near the float limit) give no finite "
            "arrival cost over the room order"
        )
    if len(rooms) <= opts.exact_max_rooms:
        method, order = SolveMethod.EXACT, solve_exact(problem)
    else:
        method, order = SolveMethod.HEURISTIC, solve_heuristic(problem, budget=budget)
    if sorted(order) != list(range(len(rooms))):  # the solvers' contract, kept visible
        raise RuntimeError(f"the {method.value} solver returned no permutation of the rooms")
    arrivals = arrival_costs(order, problem)
    stops = [start_node, *(rooms[i] for i in order)]
    room_order = tuple(
        RoomVisit(
            rooms[i],
            float(problem.success[i]),
            a,
            travel.path(prev, rooms[i], within=float(leg)),
            len(observed.get(rooms[i], ())),
        )
        for i, a, prev, leg in zip(order, arrivals, stops, legs(order, problem), strict=False)
    )
    success = independence_product(room_p[r] for r in rooms)
    return Plan(
        task=task,
        targets=tuple(targets),
        room_order=room_order,
        expected_cost=expected_cost(order, problem),
        success_probability=success,
        method=method,
        expected_cost_if_found=expected_cost_if_found(order, problem),
        objective=opts.objective,
        warnings=tuple(warnings),
        unreachable=tuple(unreachable),
        cost_mode=travel.mode,
        start_node=start_node,
        room_source=source,
    )


def _model_rooms(
    graph: SceneGraph,
    given: Mapping[str, float],
    observed: Mapping[str, list[float]],
    candidates: list[Candidate],
    start_costs: Mapping[str, float],
    opts: PlanOptions,
    warnings: list[str],
) -> dict[str, float]:
    """P_r for the rooms of the order, from the model's room probabilities (graph order)."""
    tried: dict[str, list[float]] = {}  # room → p of its excluded (already tried) candidates
    for c in candidates:
        if c.room is not None and _is_excluded(graph, c.id, opts.excluded):
            tried.setdefault(c.room, []).append(c.probability)
    holds_candidates = {c.room for c in candidates}
    out: dict[str, float] = {}
    missing: list[str] = []
    unreachable = 0  # rooms without candidates (those with are listed in Plan.unreachable)
    for node in graph.nodes_in(Layer.ROOM):
        r = node.id
        if r not in observed and not opts.include_unobserved:
            continue
        if r in opts.visited or _is_excluded(graph, r, opts.excluded):
            continue
        if r not in start_costs or not math.isfinite(start_costs[r]):
            unreachable += r in given and r not in holds_candidates
            continue
        if r in given:
            out[r] = after_failures(given[r], tried.get(r, ()), observed.get(r, ()))
        elif r in observed:  # a candidate room the mapping lacks
            missing.append(r)
            out[r] = independence_product(observed[r])
    if missing:
        warnings.append(
            f"no room probability for {len(missing)} room(s) with candidates, using the "
            "independence product of their candidates: " + ", ".join(repr(r) for r in missing[:8])
        )
    if unreachable:
        warnings.append(
            f"{unreachable} room(s) without observed candidates cannot be reached from the "
            "start and are not in the room order"
        )
    return out
