"""A uHumans2-style apartment in Spark-DSG's older JSON encoding (before Spark-DSG 1.1: no
header, `layer_ids`, colours as [r, g, b], boxes as min/max, agents by `prefix`): objects with
integer `semantic_label`s and no names, places, one room and agent poses; the label space that
names its labels is `data/apartment_label_space.yaml`.

`python -m tests.model.interop.apartment` rewrites `data/apartment_dsg.json` (a test checks the
file is what this module builds)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

DATA = Path(__file__).parent / "data"
GRAPH_FILE = DATA / "apartment_dsg.json"
LABEL_SPACE_FILE = DATA / "apartment_label_space.yaml"
NO_LABEL = 4294967295  # Spark-DSG's NO_SEMANTIC_LABEL
CHAIR, TABLE, LAMP = 7, 12, 19  # the apartment's label ids (apartment_label_space.yaml)
OBJECTS_LAYER, PLACES_LAYER, ROOMS_LAYER, AGENTS_PREFIX = 2, 3, 4, ord("a")
# (label, position, place index): three chairs around two tables, a lamp by each.
OBJECTS = [
    (CHAIR, (0.6, 0.4, 0.45), 0),
    (CHAIR, (1.4, 0.4, 0.45), 1),
    (CHAIR, (3.4, 2.6, 0.45), 7),
    (TABLE, (1.0, 1.0, 0.75), 1),
    (TABLE, (3.8, 2.0, 0.75), 6),
    (LAMP, (0.2, 3.0, 1.60), 8),
    (LAMP, (4.4, 0.2, 1.60), 3),
]
PLACE_GRID = (4, 3)  # columns × rows of places, 1.5 m apart


def symbol(prefix: str, index: int) -> int:
    """A NodeSymbol's integer id: the prefix character in the top byte."""
    return (ord(prefix) << 56) | index


def _common(position: tuple[float, float, float], label: int) -> dict[str, Any]:
    return {
        "position": list(position),
        "last_update_time_ns": 0,
        "is_active": False,
        "is_predicted": False,
        "metadata": {},
        "name": "",
        "color": [0, 0, 0],
        "bounding_box": {"type": "INVALID", "min": [0.0, 0.0, 0.0], "max": [0.0, 0.0, 0.0]},
        "semantic_label": label,
    }


def _node(node_id: int, layer: int, attributes: dict[str, Any]) -> dict[str, Any]:
    return {"id": node_id, "layer": layer, "attributes": attributes}


def _edge(source: int, target: int) -> dict[str, Any]:
    info = {"type": "EdgeAttributes", "weight": 1.0, "weighted": False, "metadata": {}}
    return {"source": source, "target": target, "info": info}


def place_positions() -> list[tuple[float, float, float]]:
    cols, rows = PLACE_GRID
    return [(0.5 + 1.5 * c, 0.5 + 1.5 * r, 0.0) for r in range(rows) for c in range(cols)]


def apartment_document(agent_poses: int = 10) -> dict[str, Any]:
    """The apartment as a parsed JSON document in the older encoding."""
    places = place_positions()
    nodes: list[dict[str, Any]] = []
    edges: list[dict[str, Any]] = []
    room = symbol("R", 0)
    cx = sum(p[0] for p in places) / len(places)
    cy = sum(p[1] for p in places) / len(places)
    nodes.append(
        _node(
            room,
            ROOMS_LAYER,
            {"type": "RoomNodeAttributes", **_common((cx, cy, 0.0), NO_LABEL)},
        )
    )
    cols, _ = PLACE_GRID
    for i, pos in enumerate(places):
        attrs = {
            "type": "PlaceNodeAttributes",
            **_common(pos, NO_LABEL),
            "distance": 0.5,
            "num_basis_points": 0,
            "voxblox_mesh_connections": [],
            "pcl_mesh_connections": [],
            "mesh_vertex_labels": [],
            "deformation_connections": [],
            "real_place": True,
        }
        nodes.append(_node(symbol("p", i), PLACES_LAYER, attrs))
        edges.append(_edge(room, symbol("p", i)))
        if (i + 1) % cols:  # the neighbour to the right
            edges.append(_edge(symbol("p", i), symbol("p", i + 1)))
        if i + cols < len(places):  # the neighbour above
            edges.append(_edge(symbol("p", i), symbol("p", i + cols)))
    for i, (label, pos, place) in enumerate(OBJECTS):
        attrs = {
            "type": "ObjectNodeAttributes",
            **_common(pos, label),
            "registered": False,
            "world_R_object": {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0},
            "mesh_connections": [],
        }
        nodes.append(_node(symbol("O", i), OBJECTS_LAYER, attrs))
        edges.append(_edge(symbol("p", place), symbol("O", i)))
    for k in range(agent_poses):  # the robot's trajectory across the apartment
        pos = (
            0.5 + 4.5 * k / max(agent_poses - 1, 1),
            0.5 + 3.0 * k / max(agent_poses - 1, 1),
            1.0,
        )
        attrs = {
            "type": "AgentNodeAttributes",
            "position": list(pos),
            "last_update_time_ns": 0,
            "is_active": False,
            "is_predicted": False,
            "metadata": {},
            "timestamp": 100_000_000 * k,
            "world_R_body": {"w": 1.0, "x": 0.0, "y": 0.0, "z": 0.0},
            "external_key": k,
            "dbow_ids": None,
            "dbow_values": None,
        }
        node = _node(symbol("a", k), OBJECTS_LAYER, attrs)
        node["prefix"] = AGENTS_PREFIX
        node["timestamp"] = 100_000_000 * k
        nodes.append(node)
        if k:
            edges.append(_edge(symbol("a", k - 1), symbol("a", k)))
        nearest = min(range(len(places)), key=lambda i: _dist2(places[i], pos))
        edges.append(_edge(symbol("p", nearest), symbol("a", k)))
    return {
        "directed": False,
        "multigraph": False,
        "layer_ids": [OBJECTS_LAYER, PLACES_LAYER, ROOMS_LAYER, 5],
        "mesh_layer_id": 1,
        "nodes": nodes,
        "edges": edges,
    }


def _dist2(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    return sum((x - y) ** 2 for x, y in zip(a, b, strict=True))


def apartment_text() -> str:
    """The document as the committed file holds it."""
    return json.dumps(apartment_document(), indent=1) + "\n"


if __name__ == "__main__":
    GRAPH_FILE.write_text(apartment_text(), encoding="utf-8")
    print(f"wrote {GRAPH_FILE}")
