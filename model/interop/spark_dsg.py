"""Spark-DSG (Hydra) scene graphs into our `SceneGraph` (reading files: `spark_dsg_io`; the way
back and annotations: `spark_dsg_export`)."""

from __future__ import annotations

import math
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from model.graph.document import limit_problems
from model.graph.errors import GraphTooLargeError
from model.graph.scene_graph import (
    LAYER_RANK,
    Edge,
    Layer,
    Node,
    Problem,
    Relation,
    SceneGraph,
    SceneGraphError,
)
from model.graph.types import GraphLimits
from model.interop.spark_dsg_io import SparkDsgError, import_spark_dsg, load_spark_dsg
from model.taxonomy.label_space import LabelSpace
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping

CECI_KEY = "ceci"  # reserved key in node and graph metadata written by `to_spark_dsg`
BUILDING_ID = "building"
WARNING_PREFIX = "Spark-DSG import: "  # on conversion warnings in a request's graph warnings
FLAGS = ("is_active", "is_predicted")
# DsgLayers attribute name → our layer.
DSG_LAYER_NAMES: dict[str, Layer] = {
    "BUILDINGS": Layer.BUILDING,
    "ROOMS": Layer.ROOM,
    "PLACES": Layer.PLACE,
    "OBJECTS": Layer.OBJECT,
}
# Where a warning about unnamed semantic labels points.
LABELSPACE_HINT = (
    "give the run's Hydra label space: the request's `labelspace` field, the CECI_LABELSPACE "
    "setting or `--labelspace FILE`"
)
# What a malformed document can make spark_dsg's loader or the converter raise besides
# SparkDsgError (e.g. TypeError for a graph `metadata` that is not an object).
_UNREADABLE = (RuntimeError, TypeError, ValueError, KeyError, AttributeError, OverflowError)


@dataclass(slots=True)
class ConvertedGraph:
    """Our graph, the map from our node ids to Spark-DSG integer ids, and conversion warnings."""

    graph: SceneGraph
    id_map: dict[str, int]
    warnings: list[str] = field(default_factory=list)


def load_spark_dsg_json(
    source: str | os.PathLike[str] | Mapping[str, Any],
    mapping: RawMapping | None = None,
    label_space: LabelSpace | None = None,
) -> ConvertedGraph:
    """Read a saved Spark-DSG graph (path, JSON text or parsed document) into our graph.
    Raises SparkDsgError, MissingExtraError or SceneGraphError."""
    loaded = load_spark_dsg(source)
    return from_spark_dsg(loaded.dsg, mapping, loaded.warnings, label_space)


@dataclass(frozen=True, slots=True)
class SparkDsgInput:
    """A Spark-DSG graph as read (`dsg`, a `spark_dsg.DynamicSceneGraph`) and converted to ours."""

    dsg: Any
    converted: ConvertedGraph


def read_spark_dsg_input(
    source: Mapping[str, Any] | str | os.PathLike[str],
    limits: GraphLimits | None = None,
    label_space: LabelSpace | None = None,
) -> SparkDsgInput:
    """Read a request's Spark-DSG graph (parsed JSON, or a `.json`/`.sparkdsg` file) and convert
    it (objects' semantic labels named by the graph's own labelspace, else `label_space`),
    `nodes` held to `limits.max_nodes` before it is read. Raises SceneGraphError,
    GraphTooLargeError or MissingExtraError."""
    if limits is not None and isinstance(source, Mapping):
        nodes = source.get("nodes")
        if isinstance(nodes, list) and len(nodes) > limits.max_nodes:
            raise GraphTooLargeError(len(nodes), limits.max_nodes)
    try:
        loaded = load_spark_dsg(source)
        dsg = loaded.dsg
        converted = from_spark_dsg(dsg, None, loaded.warnings, label_space)
    except SceneGraphError:
        raise
    except SparkDsgError as exc:
        raise SceneGraphError(Problem((), p) for p in exc.problems) from exc
    except _UNREADABLE as exc:
        msg = f"not a readable Spark-DSG graph ({type(exc).__name__}: {exc})"
        raise SceneGraphError([Problem((), msg)]) from exc
    graph = converted.graph
    if limits is not None:
        if len(graph.nodes) > limits.max_nodes:
            raise GraphTooLargeError(len(graph.nodes), limits.max_nodes)
        problems = limit_problems(graph.nodes, limits)
        if problems:
            raise SceneGraphError(problems)
    graph.warnings.extend(WARNING_PREFIX + w for w in converted.warnings)
    return SparkDsgInput(dsg, converted)


@dataclass(slots=True)
class _Imported:
    value: int
    symbol: str
    layer: Layer
    node: Node


def from_spark_dsg(
    dsg: Any,
    mapping: RawMapping | None = None,
    load_warnings: Sequence[str] = (),
    label_space: LabelSpace | None = None,
) -> ConvertedGraph:
    """Convert a `DynamicSceneGraph` into our graph (rules: docs/formats.md), `load_warnings`
    first. An object's semantic label is named by the graph's own labelspace for its layer,
    else by `label_space`. Raises SparkDsgError when no node is in a layer this model reads."""
    sd = import_spark_dsg("Spark-DSG conversion")
    raw_mapping = mapping or load_raw_mapping()
    layer_of = _layer_table(sd, dsg)
    names_of = _layer_names(dsg)
    labelspaces: dict[tuple[int, int], Any] = {}
    warnings: list[str] = list(load_warnings)
    skipped: Counter[str] = Counter()
    unnamed_labels: Counter[str] = Counter()
    unnamed_objects: dict[int, int] = {}  # semantic label → objects it leaves unnamed
    bad_positions: list[str] = []

    imported: list[_Imported] = []
    for dnode in dsg.nodes:
        key = (int(dnode.layer.layer), int(dnode.layer.partition))
        layer = layer_of.get(key)
        if layer is None or type(dnode.attributes).__name__ == "AgentNodeAttributes":
            skipped[_describe_layer(key, names_of)] += 1
            continue
        symbol = str(dnode.id)
        attrs = dnode.attributes
        meta = json_metadata(attrs)
        ceci = meta.pop(CECI_KEY, None)
        ceci = ceci if isinstance(ceci, Mapping) else {}
        for flag in FLAGS:
            if bool(getattr(attrs, flag, False)):
                meta[flag] = True
        given = label_space if layer is Layer.OBJECT else None
        raw = _raw_name(sd, dsg, dnode, key, symbol, labelspaces, given)
        if isinstance(raw, int):  # the graph's labelspace lacks it, or there is none
            if layer is Layer.OBJECT and not labelspaces.get(key):
                unnamed_objects[raw] = unnamed_objects.get(raw, 0) + 1
            else:
                unnamed_labels[f"layer {key[0]}"] += 1
            raw = None
        label, raw_label = _label(raw, layer, raw_mapping)
        if "label" in ceci and isinstance(ceci["label"], str) and ceci["label"].strip():
            label = ceci["label"]
        if "raw_label" in ceci and (
            ceci["raw_label"] is None or isinstance(ceci["raw_label"], str)
        ):
            raw_label = ceci["raw_label"]
        position = _position(attrs.position)
        if position is None:
            bad_positions.append(symbol)
        if ceci.get("no_position") is True:
            position = None
        our_id = ceci["id"] if isinstance(ceci.get("id"), str) and ceci["id"] else symbol
        node = Node(our_id, layer, label, position, raw_label, meta)
        imported.append(_Imported(int(dnode.id.value), symbol, layer, node))

    if not imported:
        found = ", ".join(f"{n} in {where}" for where, n in sorted(skipped.items())) or "none"
        raise SparkDsgError(
            [
                f"graph has no node in a layer this model reads (objects, places, rooms, "
                f"buildings; found: {found})"
            ]
        )
    _resolve_id_collisions(imported, warnings)
    by_value = {imp.value: imp for imp in imported}

    parents: dict[int, list[int]] = {}
    adjacent: list[Edge] = []
    edge_skips: Counter[str] = Counter()
    for dedge in dsg.edges:
        src, dst = by_value.get(int(dedge.source)), by_value.get(int(dedge.target))
        if src is None or dst is None:
            edge_skips["touching a skipped node"] += 1
            continue
        if src.layer is dst.layer:
            if src.layer in (Layer.ROOM, Layer.PLACE):
                adjacent.append(Edge(src.node.id, dst.node.id, Relation.ADJACENT))
            else:
                edge_skips[f"between two {src.layer.value} nodes"] += 1
            continue
        parent, child = (src, dst) if LAYER_RANK[src.layer] < LAYER_RANK[dst.layer] else (dst, src)
        parents.setdefault(child.value, []).append(parent.value)

    ordered_imports = sorted(imported, key=lambda i: (LAYER_RANK[i.layer], i.value))
    contains: list[Edge] = []
    extra_parents = 0
    for child in ordered_imports:
        candidates = parents.get(child.value)
        if not candidates:
            continue
        # Nearest layer first (highest rank above the child), then lowest id.
        ordered = sorted(set(candidates), key=lambda v: (-LAYER_RANK[by_value[v].layer], v))
        extra_parents += len(ordered) - 1
        contains.append(Edge(by_value[ordered[0]].node.id, child.node.id))

    nodes = [imp.node for imp in ordered_imports]
    id_map = {imp.node.id: imp.value for imp in imported}
    # May insert a synthesized building into `nodes`; it has no Spark-DSG id, so no id_map entry.
    contains = _building_edges(nodes, contains, warnings) + contains

    for where, count in sorted(skipped.items()):
        warnings.append(f"skipped {count} node(s) in {where}: not a layer this model reads")
    for why, count in sorted(edge_skips.items()):
        warnings.append(f"skipped {count} edge(s) {why}")
    if extra_parents:
        warnings.append(
            f"dropped {extra_parents} extra parent link(s): each node keeps the parent in the "
            "nearest layer (object → place before object → room)"
        )
    for where, count in sorted(unnamed_labels.items()):
        warnings.append(
            f"{count} node(s) in {where} have a semantic_label with no name in the labelspace"
        )
    if unnamed_objects:
        warnings.append(_unnamed_warning(unnamed_objects, label_space))
    if bad_positions:
        warnings.append(
            f"{len(bad_positions)} node(s) have no finite position: {sorted(bad_positions)[:10]}"
        )

    metadata: dict[str, Any] = {"source_format": "spark_dsg"}
    graph_ceci = json_metadata(dsg).get(CECI_KEY)
    if isinstance(graph_ceci, Mapping) and isinstance(graph_ceci.get("graph"), Mapping):
        restored = {k: v for k, v in graph_ceci["graph"].items() if k != "import_warnings"}
        metadata = {**restored, **metadata}
    if warnings:
        metadata["import_warnings"] = list(warnings)
    graph = SceneGraph(nodes, contains + adjacent, metadata)
    return ConvertedGraph(graph, id_map, warnings)


def _layer_table(sd: ModuleType, dsg: Any) -> dict[tuple[int, int], Layer]:
    """(layer id, partition) → our layer, from the graph's layer names or the library default."""
    table: dict[tuple[int, int], Layer] = {}
    for attr, layer in DSG_LAYER_NAMES.items():
        name = getattr(sd.DsgLayers, attr)
        key = dsg.get_layer_key(name) or sd.DsgLayers.name_to_layer_id(name)
        if key is not None:
            table[(int(key.layer), int(key.partition))] = layer
    return table


def _layer_names(dsg: Any) -> dict[tuple[int, int], list[str]]:
    out: dict[tuple[int, int], list[str]] = {}
    for name, key in dict(dsg.layer_names).items():
        out.setdefault((int(key.layer), int(key.partition)), []).append(str(name))
    return out


def _describe_layer(key: tuple[int, int], names_of: Mapping[tuple[int, int], list[str]]) -> str:
    layer, partition = key
    where = f"layer {layer}" + (f" partition {partition}" if partition else "")
    if partition and 32 < partition < 127:
        where += f" ({chr(partition)!r})"
    names = names_of.get(key)
    return f"{where} [{'/'.join(sorted(names))}]" if names and not partition else where


def json_metadata(attrs: Any) -> dict[str, Any]:
    """A node's (or graph's) metadata as a fresh dict."""
    try:
        return dict(attrs.metadata.get())
    except (AttributeError, ValueError):
        return {}


def _raw_name(
    sd: ModuleType,
    dsg: Any,
    dnode: Any,
    key: tuple[int, int],
    symbol: str,
    labelspaces: dict[tuple[int, int], Any],
    given: LabelSpace | None,
) -> str | int | None:
    """The node's name, else its semantic label's name in the graph's labelspace for the layer
    (else in `given`); the semantic label itself when nothing names it; None without one."""
    attrs = dnode.attributes
    name = str(getattr(attrs, "name", "") or "").strip()
    if name and name != symbol:
        return name
    semantic = getattr(attrs, "semantic_label", None)
    if semantic is None or semantic == getattr(attrs, "NO_SEMANTIC_LABEL", None):
        return None
    if key not in labelspaces:
        labelspaces[key] = _labelspace(dsg, key)
    space = labelspaces[key]
    if space:
        category = space.get_category(int(semantic))
    else:
        category = given.names.get(int(semantic)) if given is not None else None
    return str(category) if category else int(semantic)


def _unnamed_warning(unnamed: Mapping[int, int], given: LabelSpace | None) -> str:
    """One warning for the objects whose semantic labels nothing names."""
    count = sum(unnamed.values())
    ids = sorted(unnamed)
    shown = ", ".join(map(str, ids[:20])) + (f" and {len(ids) - 20} more" if len(ids) > 20 else "")
    if given is None:
        return (
            f"{count} object(s) have a semantic_label but no name (labels {shown}) and the graph "
            f"carries no labelspace for them: they are 'unknown'; {LABELSPACE_HINT}"
        )
    return (
        f"{count} object(s) have a semantic_label that label space {given.name!r} does not name "
        f"(labels {shown}): they are 'unknown'"
    )


def _labelspace(dsg: Any, key: tuple[int, int]) -> Any:
    """The labelspace set for a layer key, or by one of the layer's names; None when absent."""
    space = dsg.get_labelspace(key[0], key[1])
    if space:
        return space
    for name, lkey in dict(dsg.layer_names).items():
        if (int(lkey.layer), int(lkey.partition)) == key:
            space = dsg.get_labelspace(str(name))
            if space:
                return space
    return None


def _label(raw: str | None, layer: Layer, mapping: RawMapping) -> tuple[str, str | None]:
    """(label, raw_label): the class the raw name resolves to, else the raw name itself."""
    if raw is None:
        return ("unknown" if layer is Layer.OBJECT else layer.value), None
    resolved = mapping.resolve(raw)
    return (resolved.cls if resolved.cls is not None else raw), raw


def _position(value: Any) -> tuple[float, float, float] | None:
    try:
        xyz = [float(v) for v in value]
    except (TypeError, ValueError):
        return None
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        return None
    return (xyz[0], xyz[1], xyz[2])


def _resolve_id_collisions(imported: list[_Imported], warnings: list[str]) -> None:
    """Ids restored from `ceci` metadata fall back to the symbol string when they collide."""
    counts = Counter(imp.node.id for imp in imported)
    symbols = {imp.symbol for imp in imported}
    clashes = []
    for imp in imported:
        nid = imp.node.id
        if nid != imp.symbol and (counts[nid] > 1 or nid in symbols):
            clashes.append(nid)
            n = imp.node
            imp.node = Node(imp.symbol, n.layer, n.label, n.position, n.raw_label, n.metadata)
    if clashes:
        warnings.append(f"stored ids {sorted(set(clashes))} collide; their NodeSymbol ids are used")


def _building_edges(nodes: list[Node], contains: list[Edge], warnings: list[str]) -> list[Edge]:
    """`contains` edges putting parentless rooms and places (a place Hydra left in no room) in a
    building; synthesizes one if none exists."""
    has_parent = {e.target for e in contains}
    orphans = [
        n.id for n in nodes if n.layer in (Layer.ROOM, Layer.PLACE) and n.id not in has_parent
    ]
    buildings = [n for n in nodes if n.layer is Layer.BUILDING]
    if not buildings:
        taken = {n.id for n in nodes}
        bid, k = BUILDING_ID, 0
        while bid in taken:
            k += 1
            bid = f"{BUILDING_ID}_{k}"
        nodes.insert(0, Node(bid, Layer.BUILDING, "building", None, None, {"synthesized": True}))
        return [Edge(bid, rid) for rid in orphans]
    if len(buildings) == 1:
        return [Edge(buildings[0].id, rid) for rid in orphans]
    if orphans:
        warnings.append(
            f"{len(orphans)} room(s) or place(s) have no building parent and the graph has "
            f"{len(buildings)} buildings; they are left without one"
        )
    return []
