"""Small hand-made scene graphs for the planner tests."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from model.graph.scene_graph import SceneGraph
from model.taxonomy.raw_mapping import RawMapping, parse_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy

Pos = Sequence[float] | None


def node(node_id: str, layer: str, label: str, pos: Pos = None, **extra: Any) -> dict[str, Any]:
    d: dict[str, Any] = {"id": node_id, "layer": layer, "label": label, **extra}
    if pos is not None:
        d["position"] = list(pos)
    return d


def build(
    rooms: dict[str, Pos],
    objects: Iterable[tuple[str, str, str, Pos]],
    adjacent: Iterable[tuple[str, str]] = (),
    places: dict[str, tuple[str, Pos]] | None = None,
) -> SceneGraph:
    """A building 'b' with `rooms` {id: pos}, `places` {id: (room, pos)}, and
    `objects` (id, parent room or place, label, pos); `adjacent` joins rooms or places."""
    nodes = [node("b", "building", "building")]
    edges = []
    for rid, pos in rooms.items():
        nodes.append(node(rid, "room", "room", pos))
        edges.append({"source": "b", "target": rid})
    for pid, (rid, pos) in (places or {}).items():
        nodes.append(node(pid, "place", "place", pos))
        edges.append({"source": rid, "target": pid})
    for oid, parent, label, pos in objects:
        nodes.append(node(oid, "object", label, pos))
        edges.append({"source": parent, "target": oid})
    for a, b in adjacent:
        edges.append({"source": a, "target": b, "relation": "adjacent"})
    return SceneGraph.from_dict({"nodes": nodes, "edges": edges})


def probs(values: dict[str, float], affordance: str = "dragged") -> dict[str, dict[str, float]]:
    """{id: {affordance: p}} with the rest of the chair distribution filled in."""
    others = [a for a in ("dragged", "carried", "stepped") if a != affordance]
    return {
        i: {affordance: p, others[0]: (1 - p) / 2, others[1]: (1 - p) / 2}
        for i, p in values.items()
    }


def tiny_mapping() -> RawMapping:
    """A four-line raw mapping, so the tests do not depend on the packaged one."""
    text = (
        "raw_name\tclass\taffordances\tnote\n"
        "office chair\tchair\tdragged,carried\t\n"
        "stool\tchair\tcarried,stepped\t\n"
        "towel\tfabric\twet_surface\t\n"
        "wall\tdrop\t\t\n"
    )
    return parse_raw_mapping(text, load_taxonomy())
