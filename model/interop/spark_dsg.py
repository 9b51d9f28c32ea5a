"""Spark-DSG (Hydra) scene graphs to and from our `SceneGraph`, and affordances/plans back into them.

`spark_dsg` is the optional extra `ceci-planner[hydra]`; it is imported inside each function and
`MissingExtraError` names the extra when it is absent.

Mapping (Spark-DSG → ours):

- Layers by `DsgLayers` name: OBJECTS → object, PLACES → place, ROOMS → room, BUILDINGS → building,
  partition 0 only. Every other layer or partition (agents, mesh places, 2D places, segments...)
  is skipped and counted in the warnings.
- Id: `str(NodeSymbol)`, e.g. ``"O(12)"``; `ConvertedGraph.id_map` maps it back to the integer id.
- Label: the node's `name` (unless empty or equal to its own symbol string), else its
  `semantic_label` through the layer's labelspace. That name becomes `raw_label`; `label` is the
  class it resolves to through the raw mapping, else the name itself. With neither, objects are
  labelled ``"unknown"`` and other layers by their layer name.
- Position: `attributes.position`. Node metadata: the DSG node's metadata, plus ``is_active`` /
  ``is_predicted`` when those flags are set.
- Edges: parent links become `contains` (parent = the node in the higher layer); a node with
  several parents keeps the one in the nearest layer (object → place before object → room), then
  the lowest id. Edges within the room and place layers become `adjacent`; others are skipped.
- A building ``"building"`` is synthesized when the graph has none; every parentless room is put
  inside it (or inside the only building, when there is exactly one).

`to_spark_dsg` writes the reserved node-metadata key ``"ceci"`` (our id when it is not a
NodeSymbol string, label, raw_label, missing position) so that `from_spark_dsg` gives back the same
graph. Saved JSON documents start with the top-level key ``"SPARK_DSG_header"``.

Reading (`load_spark_dsg`) checks a JSON document before Spark-DSG sees it
(`model.interop.spark_dsg_checks`): an empty `nodes` list, and layer, partition and node ids
outside the library's unsigned ranges (which it would wrap: a partition of -5 becomes
4294967291), are errors; a header version this library does not know (newer than it, or
malformed) is a warning. What the library prints while it loads (its version notice echoes the
header's `project_name`) is captured from file descriptor 1
(`model.interop.captured_output`) and returned as escaped warnings, so that nothing a document
holds reaches the service's output raw.
"""

from __future__ import annotations

import importlib
import json
import math
import os
import re
import tempfile
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import orjson

from model.graph.scene_graph import LAYER_RANK, Edge, Layer, Node, Relation, SceneGraph
from model.interop.captured_output import library_output, printable
from model.interop.spark_dsg_checks import header_warnings, range_problems
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping

HYDRA_EXTRA = "ceci-planner[hydra]"
SPARK_DSG_HEADER = "SPARK_DSG_header"
CECI_KEY = "ceci"  # reserved key in node and graph metadata written by `to_spark_dsg`
AFFORDANCE_KEY = "affordance"
PLAN_KEY = "plan"
BUILDING_ID = "building"
SAVE_SUFFIXES = (".json", ".sparkdsg", ".bson", "")

# DsgLayers attribute name → our layer.
DSG_LAYER_NAMES: dict[str, Layer] = {
    "BUILDINGS": Layer.BUILDING,
    "ROOMS": Layer.ROOM,
    "PLACES": Layer.PLACE,
    "OBJECTS": Layer.OBJECT,
}
# Our layer → (DsgLayers attribute name, node-attribute class, NodeSymbol category for new ids).
_EXPORT: dict[Layer, tuple[str, str, str]] = {
    Layer.BUILDING: ("BUILDINGS", "SemanticNodeAttributes", "B"),
    Layer.ROOM: ("ROOMS", "RoomNodeAttributes", "R"),
    Layer.PLACE: ("PLACES", "PlaceNodeAttributes", "p"),
    Layer.OBJECT: ("OBJECTS", "ObjectNodeAttributes", "O"),
}
_FLAGS = ("is_active", "is_predicted")
_SYMBOL = re.compile(r"^([A-Za-z])\((\d+)\)$")


class MissingExtraError(ImportError):
    """An optional dependency is not installed; the message names the extra that provides it."""

    def __init__(self, feature: str, module: str, extra: str = HYDRA_EXTRA):
        self.feature = feature
        self.module = module
        self.extra = extra
        super().__init__(
            f"{feature} needs the optional package {module!r}, which is not installed; "
            f"install it with: pip install '{extra}'"
        )


class SparkDsgError(ValueError):
    """A Spark-DSG document or annotation is invalid; lists every problem found."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


@dataclass(slots=True)
class ConvertedGraph:
    """Our graph, the map from our node ids to Spark-DSG integer ids, and conversion warnings."""

    graph: SceneGraph
    id_map: dict[str, int]
    warnings: list[str] = field(default_factory=list)


def import_spark_dsg(
    feature: str = "Spark-DSG conversion", module: str = "spark_dsg"
) -> ModuleType:
    """Import `spark_dsg` (or one of its submodules), or raise `MissingExtraError`."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(feature, module) from exc


def is_spark_dsg_document(data: Any) -> bool:
    """Whether a parsed JSON value looks like a saved Spark-DSG graph.

    Spark-DSG ≥ 1.1 writes the top-level key ``SPARK_DSG_header``; older files have none but
    carry ``layer_ids`` and nodes with ``attributes``.
    """
    if not isinstance(data, Mapping):
        return False
    if SPARK_DSG_HEADER in data:
        return True
    nodes = data.get("nodes")
    return (
        "layer_ids" in data
        and isinstance(nodes, list)
        and all(isinstance(n, Mapping) and "attributes" in n for n in nodes)
    )


# --------------------------------------------------------------------------- reading
@dataclass(slots=True)
class LoadedDsg:
    """A `DynamicSceneGraph` as read, and the warnings of reading it (header, library output)."""

    dsg: Any
    warnings: list[str] = field(default_factory=list)


def read_spark_dsg(source: str | os.PathLike[str] | bytes | Mapping[str, Any]) -> Any:
    """A `DynamicSceneGraph` from a file path, JSON text, a parsed JSON document or binary bytes
    (`load_spark_dsg` without its warnings)."""
    return load_spark_dsg(source).dsg


def load_spark_dsg(source: str | os.PathLike[str] | bytes | Mapping[str, Any]) -> LoadedDsg:
    """Read a Spark-DSG graph (see the module docstring for the checks). Raises SparkDsgError."""
    sd = import_spark_dsg("reading a Spark-DSG graph")
    if isinstance(source, bytes):
        return _library_load(lambda: sd.DynamicSceneGraph.from_binary(source), "binary graph", [])
    if isinstance(source, Mapping):
        return _load_document(sd, source, "Spark-DSG document")
    if isinstance(source, str) and source.lstrip().startswith("{"):
        text = _json(source.encode("utf-8"), "Spark-DSG JSON text")
        return _load_document(sd, text, "Spark-DSG JSON text")
    path = Path(source)
    if not path.is_file():
        raise SparkDsgError([f"{path}: no such file"])
    if path.suffix not in SAVE_SUFFIXES:
        raise SparkDsgError(
            [f"{path}: unsupported extension {path.suffix!r}; expected one of {SAVE_SUFFIXES}"]
        )
    if path.suffix == ".json":  # checked as a document, like one sent over HTTP
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise SparkDsgError([f"{path}: cannot read ({exc.strerror or exc})"]) from exc
        return _load_document(sd, _json(raw, str(path)), f"Spark-DSG file {str(path)!r}")
    return _library_load(lambda: sd.DynamicSceneGraph.load(str(path)), str(path), [])


def _json(raw: bytes, what: str) -> Any:
    """Strict JSON (orjson: RFC 8259, nested at most 1024 deep); SparkDsgError saying where."""
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SparkDsgError([f"{what}: not UTF-8 text (byte {exc.start})"]) from exc
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        reason = str(exc.msg)[:200]
        if "depth limit" in reason:
            reason = "nested deeper than 1024 levels"
        raise SparkDsgError(
            [f"{what}: not valid JSON: {reason} (line {exc.lineno}, column {exc.colno})"]
        ) from exc


def _load_document(sd: ModuleType, doc: Any, what: str) -> LoadedDsg:
    """Check a parsed JSON document, then load it through a temporary file (Spark-DSG only
    loads from paths)."""
    if not is_spark_dsg_document(doc):
        raise SparkDsgError(
            [
                f"{what}: not a Spark-DSG graph; expected an object with a "
                f"{SPARK_DSG_HEADER!r} key (as DynamicSceneGraph.save writes) and a 'nodes' list"
            ]
        )
    warnings = header_warnings(doc.get(SPARK_DSG_HEADER), str(sd.version()), what, SPARK_DSG_HEADER)
    problems = range_problems(doc)
    if problems:
        raise SparkDsgError([f"{what}: {p}" for p in problems])
    with tempfile.TemporaryDirectory(prefix="ceci-dsg-") as tmp:
        path = Path(tmp) / "graph.json"
        path.write_text(json.dumps(doc), encoding="utf-8")
        return _library_load(lambda: sd.DynamicSceneGraph.load(str(path)), what, warnings)


def _library_load(load: Any, what: str, warnings: list[str]) -> LoadedDsg:
    """Run Spark-DSG's loader with its stdout captured (as warnings)."""
    with library_output() as printed:
        try:
            dsg = load()
        except (RuntimeError, ValueError) as exc:
            raise SparkDsgError(
                [f"{what}: not a readable Spark-DSG graph ({printable(str(exc))})"]
            ) from exc
    return LoadedDsg(dsg, warnings + [f"Spark-DSG said: {line}" for line in printed])


def load_spark_dsg_json(
    source: str | os.PathLike[str] | Mapping[str, Any], mapping: RawMapping | None = None
) -> ConvertedGraph:
    """Read a saved Spark-DSG graph (path, JSON text or parsed document) into our graph."""
    loaded = load_spark_dsg(source)
    return from_spark_dsg(loaded.dsg, mapping, load_warnings=loaded.warnings)


# --------------------------------------------------------------------------- Spark-DSG → ours
@dataclass(slots=True)
class _Imported:
    value: int
    symbol: str
    layer: Layer
    node: Node


def from_spark_dsg(
    dsg: Any, mapping: RawMapping | None = None, load_warnings: Sequence[str] = ()
) -> ConvertedGraph:
    """Convert a `DynamicSceneGraph` into our graph (see the module docstring for the rules).

    `load_warnings` (from `load_spark_dsg`) come first in the result's warnings. Raises
    SparkDsgError when no node is in a layer this model reads."""
    sd = import_spark_dsg("Spark-DSG conversion")
    raw_mapping = mapping or load_raw_mapping()
    layer_of = _layer_table(sd, dsg)
    names_of = _layer_names(dsg)
    labelspaces: dict[tuple[int, int], Any] = {}
    warnings: list[str] = list(load_warnings)
    skipped: Counter[str] = Counter()
    unnamed_labels: Counter[str] = Counter()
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
        meta = _json_metadata(attrs)
        ceci = meta.pop(CECI_KEY, None)
        ceci = ceci if isinstance(ceci, Mapping) else {}
        for flag in _FLAGS:
            if bool(getattr(attrs, flag, False)):
                meta[flag] = True
        raw = _raw_name(sd, dsg, dnode, key, symbol, labelspaces, unnamed_labels)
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
    if bad_positions:
        warnings.append(
            f"{len(bad_positions)} node(s) have no finite position: {sorted(bad_positions)[:10]}"
        )

    metadata: dict[str, Any] = {"source_format": "spark_dsg"}
    graph_ceci = _graph_metadata(dsg).get(CECI_KEY)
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


def _json_metadata(attrs: Any) -> dict[str, Any]:
    """A node's (or graph's) metadata as a fresh dict."""
    try:
        return dict(attrs.metadata.get())
    except (AttributeError, ValueError):
        return {}


def _graph_metadata(dsg: Any) -> dict[str, Any]:
    return _json_metadata(dsg)


def _raw_name(
    sd: ModuleType,
    dsg: Any,
    dnode: Any,
    key: tuple[int, int],
    symbol: str,
    labelspaces: dict[tuple[int, int], Any],
    unnamed: Counter[str],
) -> str | None:
    """The node's name, else its semantic label's name in the labelspace, else None."""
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
    category = space.get_category(int(semantic)) if space else None
    if not category:
        unnamed[f"layer {key[0]}"] += 1
        return None
    return str(category)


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
    """`contains` edges putting parentless rooms in a building; synthesizes one if none exists."""
    has_parent = {e.target for e in contains}
    orphans = [n.id for n in nodes if n.layer is Layer.ROOM and n.id not in has_parent]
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
            f"{len(orphans)} room(s) have no building parent and the graph has "
            f"{len(buildings)} buildings; they are left without one"
        )
    return []


# --------------------------------------------------------------------------- ours → Spark-DSG
def to_spark_dsg(graph: SceneGraph) -> tuple[Any, dict[str, int]]:
    """Our graph as a `DynamicSceneGraph`, with the map from our ids to Spark-DSG integer ids.

    Ids that are NodeSymbol strings (``"O(12)"``) are kept; others get a fresh symbol per layer
    (B, R, p, O) and are stored in the node's ``metadata["ceci"]["id"]``. The node `name` is the
    raw label (else the label). An `adjacent` edge given in both directions becomes one edge.
    """
    sd = import_spark_dsg("Spark-DSG export")
    dsg = sd.DynamicSceneGraph()
    symbols = _assign_symbols(sd, graph)
    problems: list[str] = []
    for node in graph.nodes:
        layer_name, attrs_cls, _ = _EXPORT[node.layer]
        attrs = getattr(sd, attrs_cls)()
        attrs.position = list(node.position) if node.position is not None else [0.0, 0.0, 0.0]
        attrs.name = node.raw_label if node.raw_label is not None else node.label
        meta = dict(node.metadata)
        for flag in _FLAGS:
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
    """A copy of `dsg` with ``metadata["affordance"] = {name: probability}`` on each listed node
    and the plan under the graph metadata key ``"plan"``. Existing metadata (labelspaces
    included) is kept; earlier ``affordance`` / ``plan`` entries are replaced.

    `extra` adds per node, as ``affordance_<key>``, what else the estimate came with: its
    ``source`` (label evidence) and ``explanation`` (`extra_metadata` builds it from the
    POST /affordance items).

    Raises `SparkDsgError` listing every unknown node id and non-finite probability.
    """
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
        meta = _json_metadata(dnode.attributes)
        meta[AFFORDANCE_KEY] = clean
        for key, value in (extra or {}).get(nid, {}).items():
            meta[f"{AFFORDANCE_KEY}_{key}"] = value
        try:
            dnode.attributes.metadata.set(meta)
        except (TypeError, ValueError) as exc:
            problems.append(f"affordances[{nid!r}]: metadata not JSON-serializable ({exc})")
    if plan is not None:
        meta = _graph_metadata(out)
        meta[PLAN_KEY] = plan
        try:
            out.metadata.set(meta)
        except (TypeError, ValueError) as exc:
            problems.append(f"plan: not JSON-serializable ({exc})")
    if problems:
        raise SparkDsgError(problems)
    return out


EXTRA_KEYS = ("source", "explanation")  # POST /affordance item fields kept in the DSG


def extra_metadata(nodes: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Node id → its `source` and `explanation` (those present) from POST /affordance items."""
    out: dict[str, dict[str, Any]] = {}
    for n in nodes:
        kept = {k: n[k] for k in EXTRA_KEYS if k in n}
        if kept:
            out[str(n["id"])] = kept
    return out


def save_spark_dsg(dsg: Any, path: str | os.PathLike[str], include_mesh: bool = True) -> Path:
    """Save with `DynamicSceneGraph.save`: ``.json`` writes JSON, ``.sparkdsg``/none binary."""
    p = Path(path)
    if p.suffix not in SAVE_SUFFIXES:
        raise SparkDsgError(
            [f"{p}: unsupported extension {p.suffix!r}; expected one of {SAVE_SUFFIXES}"]
        )
    with library_output() as printed:  # it prints some failures instead of raising them
        try:
            dsg.save(str(p), include_mesh)
        except RuntimeError as exc:
            raise SparkDsgError([f"{p}: could not save ({printable(str(exc))})"]) from exc
    if printed and not p.is_file():
        raise SparkDsgError([f"{p}: could not save ({'; '.join(printed)})"])
    return p


def dump_spark_dsg_json(dsg: Any, include_mesh: bool = True) -> dict[str, Any]:
    """The JSON document `DynamicSceneGraph.save` writes, parsed (for HTTP responses)."""
    with tempfile.TemporaryDirectory(prefix="ceci-dsg-") as tmp:
        path = save_spark_dsg(dsg, Path(tmp) / "graph.json", include_mesh)
        data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data
