"""Hypothesis strategies for request bodies: valid and near-valid scene graphs, tasks, starts.

Valid graphs are random trees: one building, 1–4 rooms, optional places, 1–8 objects, each
object under a room or a place. Labels are taxonomy classes, raw detector names or unknown
strings; positions are present or missing and range up to the ±1e6 m coordinate cap. Rooms are
joined by a random subset of `adjacent` edges, so some rooms may be unreachable. Near-valid
graphs are valid ones with exactly one defect, each of which the service must refuse with a 4xx
whose `loc` names the field.
"""

from __future__ import annotations

import copy
import math
from functools import lru_cache
from typing import Any

from hypothesis import strategies as st

from model.taxonomy.raw_mapping import load_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy

Json = dict[str, Any]
COORD_CAP = 1.0e6  # the service's default CECI_MAX_COORDINATE_M


@lru_cache(maxsize=1)
def _vocabulary() -> tuple[tuple[str, ...], tuple[str, ...], dict[str, tuple[str, ...]]]:
    """(classes, some raw names, {category: affordances}) of the shipped taxonomy."""
    tax = load_taxonomy()
    raw = tuple(sorted(e.raw_name for e in load_raw_mapping(taxonomy=tax).entries.values()))
    step = max(1, len(raw) // 60)
    tasks = {name: tuple(cat.affordances) for name, cat in tax.categories.items()}
    return tuple(tax.classes), raw[::step], tasks


@lru_cache(maxsize=1)
def _category_of() -> dict[str, str]:
    """class → affordance category, for the classes that have one."""
    tax = load_taxonomy()
    return {c: cat.name for c in tax.classes if (cat := tax.category_of(c)) is not None}


def coordinates() -> st.SearchStrategy[float]:
    """Finite coordinates, including the cap itself and tiny magnitudes."""
    return st.one_of(
        st.floats(-50.0, 50.0, allow_nan=False),
        st.sampled_from([COORD_CAP, -COORD_CAP, 0.0, 1e-300, -1e-300, 123456.789]),
        st.floats(-COORD_CAP, COORD_CAP, allow_nan=False),
    )


def positions() -> st.SearchStrategy[list[float] | None]:
    return st.one_of(st.none(), st.lists(coordinates(), min_size=3, max_size=3))


def object_labels() -> st.SearchStrategy[str]:
    classes, raw, _ = _vocabulary()
    unknown = st.text(
        alphabet=st.characters(codec="utf-8", categories=("L", "N", "Zs")), min_size=1, max_size=20
    ).filter(lambda s: s.strip() != "")
    return st.one_of(st.sampled_from(classes), st.sampled_from(raw), unknown)


@st.composite
def scene_graphs(draw: st.DrawFn) -> Json:
    """A valid graph in the service's JSON shape (see the module docstring)."""
    nodes: list[Json] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[Json] = []

    def add(node: Json, parent: str) -> None:
        pos = draw(positions())
        if pos is not None:
            node["position"] = pos
        nodes.append(node)
        edges.append({"source": parent, "target": node["id"], "relation": "contains"})

    rooms = [f"r{i}" for i in range(draw(st.integers(1, 4)))]
    for rid in rooms:
        label = draw(st.sampled_from(["kitchen", "office", "corridor", "bathroom", "room"]))
        add({"id": rid, "layer": "room", "label": label}, "b")
    places = [f"p{i}" for i in range(draw(st.integers(0, 2)))]
    for pid in places:
        add({"id": pid, "layer": "place", "label": "place"}, draw(st.sampled_from(rooms)))
    for i in range(draw(st.integers(1, 8))):
        node: Json = {"id": f"o{i}", "layer": "object", "label": draw(object_labels())}
        if draw(st.booleans()):
            node["raw_label"] = draw(object_labels())
        add(node, draw(st.sampled_from(rooms + places)))
    pairs = [(a, b) for k, a in enumerate(rooms) for b in rooms[k + 1 :]]
    with_adjacency: bool = draw(st.booleans())  # without: straight-line travel costs
    if pairs and with_adjacency:
        joined: list[tuple[str, str]] = draw(
            st.lists(st.sampled_from(pairs), min_size=1, unique=True)
        )
        for a, b in joined:
            edges.append({"source": a, "target": b, "relation": "adjacent"})
    return {"nodes": nodes, "edges": edges}


@st.composite
def plan_requests(draw: st.DrawFn) -> Json:
    """A valid /plan body: a graph, a {category, affordance} task and a start room.

    The task's category is mostly one that an object of the graph has, so that plans have targets.
    """
    graph = draw(scene_graphs())
    _, _, tasks = _vocabulary()
    present = sorted(
        {_category_of()[n["label"]] for n in graph["nodes"] if n["label"] in _category_of()}
    )
    pool = present if present and draw(st.integers(0, 3)) > 0 else sorted(tasks)
    category = draw(st.sampled_from(pool))
    affordance = draw(st.sampled_from(tasks[category]))
    rooms = [n["id"] for n in graph["nodes"] if n["layer"] == "room"]
    return {
        "graph": graph,
        "task": {"category": category, "affordance": affordance},
        "start": {"node": draw(st.sampled_from(rooms))},
        "options": {"max_targets": draw(st.integers(1, 10))},
    }


def _node_index(graph: Json, draw: st.DrawFn) -> int:
    return draw(st.integers(1, len(graph["nodes"]) - 1))  # not the building


DEFECTS = (
    "drop_id",
    "drop_layer",
    "drop_label",
    "bad_layer",
    "position_text",
    "position_short",
    "position_nan",
    "position_huge",
    "duplicate_id",
    "unknown_edge_target",
    "self_loop",
    "control_char_id",
    "long_label",
    "nodes_not_list",
)


@st.composite
def near_valid_graphs(draw: st.DrawFn) -> tuple[str, Json]:
    """(defect, graph): a valid graph with one defect from `DEFECTS`.

    `position_nan` holds float('nan'): send it with `json.dumps` (which writes `NaN`).
    """
    graph = copy.deepcopy(draw(scene_graphs()))
    defect = draw(st.sampled_from(DEFECTS))
    i = _node_index(graph, draw)
    node = graph["nodes"][i]
    if defect == "drop_id":
        del node["id"]
    elif defect == "drop_layer":
        del node["layer"]
    elif defect == "drop_label":
        del node["label"]
    elif defect == "bad_layer":
        node["layer"] = draw(st.sampled_from(["floor", "", "OBJECT", "agent"]))
    elif defect == "position_text":
        node["position"] = "1, 2, 3"
    elif defect == "position_short":
        node["position"] = [1.0, 2.0]
    elif defect == "position_nan":
        node["position"] = [0.0, draw(st.sampled_from([math.nan, math.inf, -math.inf])), 0.0]
    elif defect == "position_huge":
        node["position"] = [draw(st.sampled_from([1e7, -1e308, 1e308])), 0.0, 0.0]
    elif defect == "duplicate_id":
        graph["nodes"].append(dict(node))
    elif defect == "unknown_edge_target":
        graph["edges"].append({"source": "b", "target": "ghost", "relation": "contains"})
    elif defect == "self_loop":
        graph["edges"].append({"source": node["id"], "target": node["id"], "relation": "contains"})
    elif defect == "control_char_id":
        node["id"] = node["id"] + draw(st.sampled_from(["\n", "\x00", "\x1b[31m", "\x7f"]))
    elif defect == "long_label":
        node["label"] = "x" * draw(st.integers(257, 10_000))
    elif defect == "nodes_not_list":
        graph["nodes"] = {str(k): n for k, n in enumerate(graph["nodes"])}
    return defect, graph
