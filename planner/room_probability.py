"""Room success probabilities P_r = P(room r holds an object that affords the task | graph).

Sources (`RoomSource`): the model's room expectation, or the independence product
P_r = 1 − Π_{i in r}(1 − p_i) over the room's observed candidates. Tried objects condition a
model P_r by Bayes: P'_r = (P_r − q) / (1 − q), q = 1 − Π_{tried i}(1 − p_i), floored at the
largest remaining p_i and at 0.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from enum import StrEnum

from model.graph.errors import Problem
from model.graph.scene_graph import Layer, SceneGraph
from planner.errors import AffordanceError


class RoomSource(StrEnum):
    """Where the plan's room success probabilities came from."""

    MODEL = "model"
    INDEPENDENCE_PRODUCT = "independence_product"


def check_room_probabilities(graph: SceneGraph, rooms: Mapping[str, float]) -> dict[str, float]:
    """The room probabilities as floats; `AffordanceError` naming every id that is not a room of
    the graph and every value that is not a number in [0, 1]."""
    if not isinstance(rooms, Mapping):
        raise AffordanceError(
            [Problem(("room_probabilities",), "must map room id → probability in [0, 1]")]
        )
    problems: list[Problem] = []
    out: dict[str, float] = {}
    for rid, p in rooms.items():
        loc = ("room_probabilities", str(rid))
        if rid not in graph:
            problems.append(Problem(loc, "node is not in the graph"))
        elif (layer := graph.node(rid).layer) is not Layer.ROOM:
            problems.append(Problem(loc, f"is in the {layer.value} layer, not a room"))
        elif not is_probability(p):
            problems.append(Problem(loc, f"probability {p!r} is not a number in [0, 1]"))
        else:
            out[rid] = float(p)
    if problems:
        raise AffordanceError(problems)
    return out


def is_probability(p: object) -> bool:
    """Whether `p` is a real number (not a bool) in [0, 1]."""
    return isinstance(p, int | float) and not isinstance(p, bool) and 0.0 <= p <= 1.0


def independence_product(probabilities: Iterable[float]) -> float:
    """1 − Π(1 − p_i), accumulated as P + p·(1 − P) (exact at p = 1)."""
    total = 0.0
    for p in probabilities:
        total += p * (1.0 - total)
    return total


def after_failures(p_room: float, tried: Iterable[float], remaining: Iterable[float] = ()) -> float:
    """P(room holds a suitable object | the tried objects, with estimates `tried`, failed);
    `remaining`: the estimates of the room's candidates not tried yet (a lower bound)."""
    q = independence_product(tried)
    if q <= 0.0:
        return p_room
    floor = max(remaining, default=0.0)
    if q >= 1.0:
        return floor
    return max(floor, (p_room - q) / (1.0 - q))
