"""Scene-graph value types: layers, relations, nodes, edges and the configurable input limits."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache
from typing import Annotated, Any, cast

import msgspec


class Layer(StrEnum):
    """Scene-graph layers, top to bottom."""

    BUILDING = "building"
    ROOM = "room"
    PLACE = "place"
    OBJECT = "object"


class Relation(StrEnum):
    """Edge relations. `contains` runs parent to child; `adjacent` is traversable."""

    CONTAINS = "contains"
    ADJACENT = "adjacent"


# Rank of each layer: a `contains` edge must go from a lower rank to a strictly higher one.
LAYER_RANK: dict[Layer, int] = {Layer.BUILDING: 0, Layer.ROOM: 1, Layer.PLACE: 2, Layer.OBJECT: 3}

Position = tuple[float, float, float]


DEFAULT_MAX_NODES = 20_000
DEFAULT_MAX_NAME_CHARS = 256
DEFAULT_MAX_COORDINATE_M = 1.0e6


@dataclass(frozen=True, slots=True)
class GraphLimits:
    """Limits on graph input; the service builds them from its Settings (`CECI_*`)."""

    max_nodes: int = DEFAULT_MAX_NODES
    max_name_chars: int = DEFAULT_MAX_NAME_CHARS
    max_coordinate_m: float = DEFAULT_MAX_COORDINATE_M

    @classmethod
    def from_settings(cls, settings: Any) -> GraphLimits:
        """The limits of an object with `max_nodes`, `max_name_chars` and `max_coordinate_m`."""
        return cls(settings.max_nodes, settings.max_name_chars, settings.max_coordinate_m)


DEFAULT_LIMITS = GraphLimits()


_ID_DOC = "Unique node id."
_LABEL_DOC = "Coarse class for objects (see GET /taxonomy); free for rooms."
_RAW_DOC = "The detector's own name."
_POSITION_DOC = "[x, y, z] in metres, in the map frame."


def _name(max_chars: int, min_length: int, description: str) -> Any:
    return Annotated[
        str, msgspec.Meta(min_length=min_length, max_length=max_chars, description=description)
    ]


def _position(cap: float) -> Any:
    coord = Annotated[float, msgspec.Meta(ge=-cap, le=cap)]
    return Annotated[tuple[coord, coord, coord], msgspec.Meta(description=_POSITION_DOC)]


_MAX_FLOAT = 1.7976931348623157e308
# `Node`'s own annotations: the JSON shape without limits (coordinates need only be finite).
_Finite = Annotated[float, msgspec.Meta(ge=-_MAX_FLOAT, le=_MAX_FLOAT)]
_Id = Annotated[str, msgspec.Meta(min_length=1, description=_ID_DOC)]
_Label = Annotated[str, msgspec.Meta(min_length=1, description=_LABEL_DOC)]
_RawLabel = Annotated[str, msgspec.Meta(description=_RAW_DOC)]
_Position = Annotated[tuple[_Finite, _Finite, _Finite], msgspec.Meta(description=_POSITION_DOC)]


class Node(msgspec.Struct, frozen=True, gc=False):
    """A scene-graph node. `label` is the coarse class; `raw_label` the detector's original name."""

    id: _Id
    layer: Layer
    label: _Label
    position: _Position | None = None
    raw_label: _RawLabel | None = None
    metadata: dict[str, Any] = {}


class Edge(msgspec.Struct, frozen=True, gc=False):
    """A directed edge. For `adjacent` the direction carries no meaning."""

    source: Annotated[str, msgspec.Meta(min_length=1)]
    target: Annotated[str, msgspec.Meta(min_length=1)]
    relation: Relation = Relation.CONTAINS


@lru_cache(maxsize=8)
def node_type(limits: GraphLimits | None) -> type[Node]:
    """The struct the decoder builds nodes as: `Node` itself without limits, else a subclass
    (also named Node) whose annotations add the name and coordinate limits."""
    if limits is None:
        return Node
    chars, cap = limits.max_name_chars, limits.max_coordinate_m
    fields: list[Any] = [
        ("id", _name(chars, 1, _ID_DOC)),
        ("label", _name(chars, 1, _LABEL_DOC)),
        ("position", _position(cap) | None, None),
        ("raw_label", _name(chars, 0, _RAW_DOC) | None, None),
    ]
    sub: Any = msgspec.defstruct(
        "Node", fields, bases=(Node,), module=__name__, frozen=True, gc=False
    )
    return cast("type[Node]", sub)
