"""Our `SceneGraph` into a Spark-DSG `DynamicSceneGraph`, and results written back into one."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

from model.graph.scene_graph import Layer, SceneGraph
from model.interop.spark_dsg import (
    CECI_KEY,
    FLAGS,
    SparkDsgInput,
    json_metadata,
)
from model.interop.spark_dsg_io import SparkDsgError, import_spark_dsg, save_spark_dsg
from model.work_budget import WorkBudget
from model.work_budget import check as check_budget

AFFORDANCE_KEY = "affordance"
PLAN_KEY = "plan"
EXTRA_KEYS = ("source", "explanation")  # POST /affordance item fields kept in the DSG
# Our layer → (DsgLayers attribute name, node-attribute class, NodeSymbol category for new ids).
_EXPORT: dict[Layer, tuple[str, str, str]] = {
    Layer.BUILDING: ("BUILDINGS", "SemanticNodeAttributes", "B"),
    Layer.ROOM: ("ROOMS", "RoomNodeAttributes", "R"),
    Layer.PLACE: ("PLACES", "PlaceNodeAttributes", "p"),
    Layer.OBJECT: ("OBJECTS", "ObjectNodeAttributes", "O"),
}
BUDGET_EVERY = 1000  # nodes converted between two checks of the caller's WorkBudget
_SYMBOL = re.compile(r"^([A-Za-z])\((\d+)\)$")


def to_spark_dsg(graph: SceneGraph, budget: WorkBudget | None = None) -> tuple[Any, dict[str, int]]:
    """Our graph as a `DynamicSceneGraph`, with the map from our ids to Spark-DSG integer ids.
    Raises WorkCancelled when `budget` stops it (checked every `BUDGET_EVERY` nodes)."""
    sd = import_spark_dsg("Spark-DSG export")
    dsg = sd.DynamicSceneGraph()
    symbols = _assign_symbols(sd, graph)
    problems: list[str] = []
    for i, node in enumerate(graph.nodes):
        if i % BUDGET_EVERY == 0:
            check_budget(budget)
        layer_name, attrs_cls, _ = _EXPORT[node.layer]
        attrs = getattr(sd, attrs_cls)()
        attrs.position = list(node.position) if node.position is not None else [0.0, 0.0, 0.0]
        attrs.name = node.raw_label if node.raw_label is not None else node.label
        meta = dict(node.metadata)
        for flag in FLAGS:
            setattr(attrs, flag, bool(meta.pop(flag, False)))
        ceci: dict[str, Any] = {"label": node.label, "raw_label": node.raw_label}
        if str(symbols[node.id]) != node.id:
            ceci["id"] = node.id
        if node.position is None:
            ceci["no_position"] = True
        meta[CECI_KEY] = ceci
        try:
            attrs.metadata.set(meta)
        except (TypeError, ValueError) as exc:
            problems.append(f"node {node.id!r}: metadata is not JSON-serializable ({exc})")
            continue
        if not dsg.add_node(getattr(sd.DsgLayers, layer_name), symbols[node.id], attrs):
            problems.append(f"node {node.id!r}: Spark-DSG refused it as {symbols[node.id]}")
    check_budget(budget)
    for e in graph.edges:
        dsg.insert_edge(symbols[e.source], symbols[e.target])
    if graph.metadata:
        try:
            dsg.metadata.add({CECI_KEY: {"graph": dict(graph.metadata)}})
        except (TypeError, ValueError) as exc:
            problems.append(f"graph metadata is not JSON-serializable ({exc})")
    if problems:
        raise SparkDsgError(problems)
    return dsg, {nid: int(sym.value) for nid, sym in symbols.items()}


def _assign_symbols(sd: ModuleType, graph: SceneGraph) -> dict[str, Any]:
    """Our id → NodeSymbol: kept when the id is a NodeSymbol string, else the next free index."""
    out: dict[str, Any] = {}
    used: set[tuple[str, int]] = set()
    for node in graph.nodes:
        m = _SYMBOL.match(node.id)
        if m is None:
            continue
        sym = sd.NodeSymbol(m.group(1), int(m.group(2)))
        if str(sym) == node.id:  # rejects indices that overflow the 56-bit index
            out[node.id] = sym
            used.add((m.group(1), int(m.group(2))))
    next_index: dict[str, int] = {}
    for node in graph.nodes:
        if node.id in out:
            continue
        cat = _EXPORT[node.layer][2]
        i = next_index.get(cat, 0)
        while (cat, i) in used:
            i += 1
        used.add((cat, i))
        next_index[cat] = i + 1
        out[node.id] = sd.NodeSymbol(cat, i)
    return out


# --------------------------------------------------------------------------- annotation
def annotate_spark_dsg(
    dsg: Any,
    affordances: Mapping[str, Mapping[str, float]],
    plan: Mapping[str, Any] | None,
    id_map: Mapping[str, int],
    extra: Mapping[str, Mapping[str, Any]] | None = None,
) -> Any:
    """A copy of `dsg` with ``metadata["affordance"]`` on each listed node and ``"plan"`` in the
    graph metadata (`extra` adds ``affordance_<key>``); other metadata is kept. Raises
    SparkDsgError listing unknown node ids and non-finite probabilities."""
    sd = import_spark_dsg("Spark-DSG annotation")
    out = dsg.clone()
    problems: list[str] = []
    for nid, dist in affordances.items():
        value = id_map.get(nid)
        if value is None:
            problems.append(f"affordances[{nid!r}]: node id not in id_map")
            continue
        dnode = out.find_node(sd.NodeSymbol(int(value)))
        if dnode is None:
            problems.append(f"affordances[{nid!r}]: id_map gives {value}, which is not in the DSG")
            continue
        clean: dict[str, float] = {}
        for name, p in dist.items():
            if isinstance(p, bool) or not isinstance(p, int | float) or not math.isfinite(p):
                problems.append(f"affordances[{nid!r}][{name!r}]: {p!r} is not a finite number")
                continue
            clean[str(name)] = float(p)
        meta = json_metadata(dnode.attributes)
        meta[AFFORDANCE_KEY] = clean
        for key, value in (extra or {}).get(nid, {}).items():
            meta[f"{AFFORDANCE_KEY}_{key}"] = value
        try:
            dnode.attributes.metadata.set(meta)
        except (TypeError, ValueError) as exc:
            problems.append(f"affordances[{nid!r}]: metadata not JSON-serializable ({exc})")
    if plan is not None:
        meta = json_metadata(out)
        meta[PLAN_KEY] = plan
        try:
            out.metadata.set(meta)
        except (TypeError, ValueError) as exc:
            problems.append(f"plan: not JSON-serializable ({exc})")
    if problems:
        raise SparkDsgError(problems)
    return out


def extra_metadata(nodes: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Node id → its `source` and `explanation` (those present) from POST /affordance items."""
    out: dict[str, dict[str, Any]] = {}
    for n in nodes:
        kept = {k: n[k] for k in EXTRA_KEYS if k in n}
        if kept:
            out[str(n["id"])] = kept
    return out


def write_annotated_copy(
    origin: SparkDsgInput,
    out: Path,
    nodes: Sequence[Mapping[str, Any]],
    plan: Mapping[str, Any] | None = None,
) -> Path:
    """Save the request's DSG with `metadata["affordance"]` on `nodes` and the `plan`, mesh
    included. Raises SparkDsgError or OSError."""
    affordances = {str(n["id"]): n["affordances"] for n in nodes}
    annotated = annotate_spark_dsg(
        origin.dsg, affordances, plan, origin.converted.id_map, extra_metadata(nodes)
    )
    return save_spark_dsg(annotated, out, include_mesh=True)  # its output captured
