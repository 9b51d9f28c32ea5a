"""Limits on request values that the scene-graph type itself accepts: long or control-character
names, and coordinates too large to measure distances with.

Squared distances of coordinates near 1e308 overflow to infinity, so positions are capped at
`max_coordinate_m` (default ±1e6 m, `CECI_MAX_COORDINATE_M`). Ids, labels and raw labels are
capped at `max_name_chars` (default 256, `CECI_MAX_NAME_CHARS`) and may hold any Unicode except
control characters (U+0000–U+001F, U+007F–U+009F). Each function returns error items for
`service.api.errors.invalid_body`; an empty list means the values are within the limits.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from model.graph.scene_graph import SceneGraph
from service.api.errors import error_item

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")


@dataclass(frozen=True, slots=True)
class InputLimits:
    """The limits; the service builds them from its Settings."""

    max_name_chars: int = 256
    max_coordinate_m: float = 1.0e6


def _name_problem(kind: str, value: str, limits: InputLimits) -> str | None:
    if len(value) > limits.max_name_chars:
        return (
            f"{kind} is {len(value)} characters long; at most {limits.max_name_chars} are "
            "accepted (CECI_MAX_NAME_CHARS)"
        )
    bad = _CONTROL.search(value)
    if bad is not None:
        return (
            f"{kind} contains the control character U+{ord(bad.group()):04X} at index "
            f"{bad.start()}; any other Unicode is accepted"
        )
    return None


def _position_problem(position: Sequence[float], limits: InputLimits) -> str | None:
    if any(abs(v) > limits.max_coordinate_m for v in position):
        return (
            f"position {list(position)} has a coordinate beyond ±{limits.max_coordinate_m:g} m "
            "(CECI_MAX_COORDINATE_M)"
        )
    return None


def _within_limits(graph: SceneGraph, limits: InputLimits) -> bool:
    """True when no node value is over a limit, in a few whole-graph passes (no items built).

    False may also mean "not sure" (a NaN first coordinate): `graph_problems` then checks node
    by node.
    """
    nodes = graph.nodes
    names = [n.id for n in nodes]
    names += [n.label for n in nodes]
    names += [n.raw_label for n in nodes if n.raw_label is not None]
    if max(map(len, names), default=0) > limits.max_name_chars:
        return False
    joined = "".join(names)  # joining cannot make a control character
    # For ASCII text, "printable" is exactly "no U+0000-U+001F or U+007F", and much faster.
    if not joined.isprintable() if joined.isascii() else _CONTROL.search(joined) is not None:
        return False
    coords = [v for n in nodes if n.position is not None for v in n.position]
    if not coords:
        return True
    cap = limits.max_coordinate_m
    return bool(max(coords) <= cap and min(coords) >= -cap)


def graph_problems(graph: SceneGraph, limits: InputLimits) -> list[dict[str, Any]]:
    """Items at `body.graph.nodes.<i or id>.<field>` for every node value over a limit."""
    if _within_limits(graph, limits):
        return []
    items: list[dict[str, Any]] = []
    for i, node in enumerate(graph.nodes):
        id_msg = _name_problem("id", node.id, limits)
        where: str | int = i if id_msg is not None else node.id
        if id_msg is not None:
            items.append(error_item(("body", "graph", "nodes", i, "id"), id_msg, "value_invalid"))
        fields: list[tuple[str, str | None]] = [
            ("label", _name_problem("label", node.label, limits)),
            (
                "raw_label",
                _name_problem("raw_label", node.raw_label, limits)
                if node.raw_label is not None
                else None,
            ),
            (
                "position",
                _position_problem(node.position, limits) if node.position is not None else None,
            ),
        ]
        for field, msg in fields:
            if msg is not None:
                items.append(
                    error_item(("body", "graph", "nodes", where, field), msg, "value_invalid")
                )
    return items


def start_problems(position: Sequence[float] | None, limits: InputLimits) -> list[dict[str, Any]]:
    """An item at `body.start.position` when the start position is beyond the coordinate cap."""
    if position is None:
        return []
    msg = _position_problem(position, limits)
    return [] if msg is None else [error_item(("body", "start", "position"), msg, "value_invalid")]
