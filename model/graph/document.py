"""The JSON document a scene graph travels in: decoding it, naming every problem, its schema."""

from __future__ import annotations

import copy
import re
from collections.abc import Iterable, Iterator, Mapping, Sequence
from functools import lru_cache
from operator import attrgetter
from typing import Annotated, Any, NamedTuple, TypeVar

import msgspec

from model.graph.checks import Structure, check_structure
from model.graph.errors import MAX_PROBLEMS, GraphTooLargeError, Loc, Problem, SceneGraphError
from model.graph.names import ids_visible, invisible_problem
from model.graph.types import Edge, GraphLimits, Layer, Node, Relation, node_type

_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_MAX_FLOAT = 1.7976931348623157e308
_ID = attrgetter("id")
_LABEL = attrgetter("label")
_RAW_LABEL = attrgetter("raw_label")
_METADATA = attrgetter("metadata")
T = TypeVar("T")
GRAPH_DESCRIPTION = (
    "A building → room → (place →) object graph. `contains` edges run parent to child; "
    "`adjacent` edges join two rooms or two places that a robot can travel between. "
    "Validated as a whole: every problem is reported, naming the node id or edge."
)

_LAYERS = frozenset(v.value for v in Layer)
_RELATIONS = frozenset(v.value for v in Relation)


class GraphParts(NamedTuple):
    """A graph's nodes, edges and metadata, their values and structure checked."""

    nodes: list[Node]
    edges: list[Edge]
    metadata: dict[str, Any]
    structure: Structure


@lru_cache(maxsize=8)
def document_type(limits: GraphLimits | None) -> type[msgspec.Struct]:
    """The struct our graph JSON decodes to under `limits` (None: no limits): fields `nodes`,
    `edges` and `metadata` (any JSON; only an object is kept)."""
    node_list: Any = list[node_type(limits)]  # type: ignore[misc]
    if limits is not None:
        node_list = Annotated[node_list, msgspec.Meta(max_length=limits.max_nodes)]
    return msgspec.defstruct(
        "SceneGraphDocument",
        [("nodes", node_list), ("edges", list[Edge], []), ("metadata", Any, None)],
        module=__name__,
        gc=False,
    )


def _has_big_int(value: Any) -> bool:
    """Whether a JSON value holds an integer beyond float range (which orjson, and so the
    service's strict JSON, refuses as not finite)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if type(v) is int:
            if abs(v) > _MAX_FLOAT:
                return True
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return False


def _names_clean(ids: list[str], labels: list[str], raw_labels: Iterable[str]) -> bool:
    """No control character in any name, no invisible character in an id, no blank label."""
    if not all(map(str.strip, labels)) or not ids_visible(ids):
        return False
    text = "".join(ids) + "".join(labels) + "".join(raw_labels)
    # For ASCII text "printable" is exactly "no U+0000-U+001F or U+007F", and much faster.
    return text.isprintable() if text.isascii() else _CONTROL.search(text) is None


def document_parts(doc: Any) -> GraphParts | None:
    """The parts of a decoded `document_type` struct, or None when a value needs a closer look.
    Raises SceneGraphError for graph-level problems."""
    nodes: list[Node] = doc.nodes
    ids: list[str] = list(map(_ID, nodes))
    if not _names_clean(ids, list(map(_LABEL, nodes)), filter(None, map(_RAW_LABEL, nodes))):
        return None
    metadata = doc.metadata if isinstance(doc.metadata, dict) else {}
    if (metadata or any(map(_METADATA, nodes))) and _has_big_int(
        [metadata, *filter(None, map(_METADATA, nodes))]
    ):
        return None
    return GraphParts(nodes, doc.edges, metadata, check_structure(nodes, doc.edges, ids=ids))


def parse_document(data: Any, limits: GraphLimits | None = None) -> GraphParts:
    """The graph in parsed JSON `data`. Raises GraphTooLargeError (checked first) or
    SceneGraphError listing every problem."""
    if isinstance(data, Mapping):
        nodes = data.get("nodes")
        if limits is not None and isinstance(nodes, list) and len(nodes) > limits.max_nodes:
            raise GraphTooLargeError(len(nodes), limits.max_nodes)
        doc: Any
        try:
            doc = msgspec.convert(data, document_type(limits))
        except msgspec.ValidationError:
            pass
        else:
            parts = document_parts(doc)
            if parts is not None:
                return parts
    problems, omitted = explain_counted(data, limits)
    if problems:
        raise SceneGraphError(problems, omitted)
    # Nothing is wrong: only an integer beyond float range in metadata stood in the way, which
    # Python data may hold (JSON from the service's strict decoder never does).
    doc = msgspec.convert(data, document_type(limits))
    meta = doc.metadata if isinstance(doc.metadata, dict) else {}
    return GraphParts(doc.nodes, doc.edges, meta, check_structure(doc.nodes, doc.edges))


# ------------------------------------------------------------------------------ explaining
def name_problem(kind: str, value: str, limits: GraphLimits | None) -> str | None:
    """Why a name (id, label, raw label) is over the limits, or None."""
    if limits is not None and len(value) > limits.max_name_chars:
        return (
            f"{kind} is {len(value)} characters long; at most {limits.max_name_chars} are "
            "accepted (CECI_MAX_NAME_CHARS)"
        )
    bad = _CONTROL.search(value)
    if bad is not None:
        return (
            f"{kind} contains the control character U+{ord(bad.group()):04X} at index "
            f"{bad.start()}; any other Unicode is accepted"
            + (" but invisible format characters" if kind == "id" else "")
        )
    if kind == "id":
        return invisible_problem(value)
    return None


def position_problem(position: Sequence[float], limits: GraphLimits | None) -> str | None:
    """Why 3 numbers are not a usable position (not finite, beyond the cap), or None."""
    values = [float(v) for v in position]
    if not all(abs(v) <= _MAX_FLOAT for v in values):
        return f"position {values} has NaN or infinite coordinates"
    if limits is not None and any(abs(v) > limits.max_coordinate_m for v in values):
        return (
            f"position {values} has a coordinate beyond ±{limits.max_coordinate_m:g} m "
            "(CECI_MAX_COORDINATE_M)"
        )
    return None


def _number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


_LIMIT = "value_invalid"  # the error type of values over a limit (the rest: the default)


def _node_problems(i: int, raw: Any, limits: GraphLimits | None) -> list[Problem]:
    """The problems of one node: at its id when the id itself has none, else at its index."""
    if not isinstance(raw, Mapping):
        return [Problem(("nodes", i), "node must be an object")]
    out: list[Problem] = []
    nid = raw.get("id")
    if not isinstance(nid, str) or not nid:
        out.append(Problem(("nodes", i, "id"), "id must be a non-empty string"))
        usable = None
    else:
        msg = name_problem("id", nid, limits)
        if msg is not None:
            out.append(Problem(("nodes", i, "id"), msg, _LIMIT))
        usable = nid if msg is None else None
    where: str | int = usable if usable is not None else i
    layer = raw.get("layer")
    if not isinstance(layer, str) or layer not in _LAYERS:
        msg = f"unknown layer {layer!r}; expected one of {[v.value for v in Layer]}"
        out.append(Problem(("nodes", where, "layer"), msg))
    label = raw.get("label")
    if not isinstance(label, str) or not label.strip():
        out.append(Problem(("nodes", where, "label"), "label must be a non-empty string"))
    elif (msg := name_problem("label", label, limits)) is not None:
        out.append(Problem(("nodes", where, "label"), msg, _LIMIT))
    position = raw.get("position")
    if position is not None:
        if (
            not isinstance(position, list | tuple)
            or len(position) != 3
            or not all(_number(v) for v in position)
        ):
            msg = "position must be 3 numbers [x, y, z]"
            out.append(Problem(("nodes", where, "position"), msg))
        elif (msg := position_problem(position, limits)) is not None:
            kind = None if msg.endswith("infinite coordinates") else _LIMIT
            out.append(Problem(("nodes", where, "position"), msg, kind))
    raw_label = raw.get("raw_label")
    if raw_label is not None:
        if not isinstance(raw_label, str):
            out.append(Problem(("nodes", where, "raw_label"), "raw_label must be a string"))
        elif (msg := name_problem("raw_label", raw_label, limits)) is not None:
            out.append(Problem(("nodes", where, "raw_label"), msg, _LIMIT))
    if not isinstance(raw.get("metadata", {}), Mapping):
        out.append(Problem(("nodes", where, "metadata"), "metadata must be an object"))
    return out


def _edge_problems(j: int, raw: Any) -> list[Problem]:
    if not isinstance(raw, Mapping):
        return [Problem(("edges", j), "edge must be an object")]
    out = [
        Problem(("edges", j, key), f"{key} must be a non-empty string")
        for key in ("source", "target")
        if not isinstance(raw.get(key), str) or not raw.get(key)
    ]
    relation = raw.get("relation", "contains")
    if not isinstance(relation, str) or relation not in _RELATIONS:
        msg = f"unknown relation {relation!r}; expected one of {[v.value for v in Relation]}"
        out.append(Problem(("edges", j, "relation"), msg))
    return out


def explain(data: Any, limits: GraphLimits | None = None) -> list[Problem]:
    """The problems of graph JSON `data` (at most MAX_PROBLEMS; see `explain_counted`)."""
    return explain_counted(data, limits)[0]


def explain_counted(data: Any, limits: GraphLimits | None = None) -> tuple[list[Problem], int]:
    """The problems of graph JSON `data`, field by field, then the graph-level problems among
    the nodes and edges without one, and how many more were found than listed."""
    if not isinstance(data, Mapping):
        return [Problem((), "scene graph must be a JSON object")], 0
    problems: list[Problem] = []
    omitted = 0
    raw_nodes, raw_edges = data.get("nodes"), data.get("edges", [])
    if not isinstance(raw_nodes, list):
        problems.append(Problem(("nodes",), "'nodes' must be a list"))
        raw_nodes = []
    if not isinstance(raw_edges, list):
        problems.append(Problem(("edges",), "'edges' must be a list"))
        raw_edges = []
    node_t = node_type(limits)
    good_nodes: list[tuple[int, Node]] = []
    failed_ids: set[str] = set()
    for i, raw in enumerate(raw_nodes):
        if len(problems) >= MAX_PROBLEMS and not isinstance(raw, Mapping):
            omitted += 1  # "node must be an object", counted only
            continue
        found = _node_problems(i, raw, limits)
        node = _converted(raw, node_t, ("nodes", i), found)
        if node is None:
            omitted += _add(problems, found)
            if isinstance(raw, Mapping) and isinstance(raw.get("id"), str):
                failed_ids.add(raw["id"])
        else:
            good_nodes.append((i, node))
    good_edges: list[tuple[int, Edge]] = []
    for j, raw in enumerate(raw_edges):
        if len(problems) >= MAX_PROBLEMS and not isinstance(raw, Mapping):
            omitted += 1  # "edge must be an object", counted only
            continue
        found = _edge_problems(j, raw)
        edge = _converted(raw, Edge, ("edges", j), found)
        if edge is None:
            omitted += _add(problems, found)
        elif edge.source not in failed_ids and edge.target not in failed_ids:
            good_edges.append((j, edge))
    if not problems:
        structural, more = _structural(good_nodes, good_edges)
        return (structural, more) if structural else (_leftover(data, limits), 0)
    if good_nodes:
        structural, more = _structural(good_nodes, good_edges)
        omitted += _add(problems, structural) + more
    return problems, omitted


def _add(problems: list[Problem], found: list[Problem]) -> int:
    """Append `found` while `problems` holds fewer than MAX_PROBLEMS; return how many did not
    fit."""
    room = max(0, MAX_PROBLEMS - len(problems))
    problems += found[:room]
    return max(0, len(found) - room)


def _converted(raw: Any, struct: type[T], loc: Loc, found: list[Problem]) -> T | None:
    """`raw` as `struct` when `found` is empty and the decoder agrees; else None, with the
    decoder's own message added to `found` if it refuses what the field checks let through."""
    if found:
        return None
    try:
        return msgspec.convert(raw, struct)
    except msgspec.ValidationError as exc:
        found.append(Problem(loc, str(exc)))
        return None


def _structural(
    nodes: list[tuple[int, Node]], edges: list[tuple[int, Edge]]
) -> tuple[list[Problem], int]:
    """Graph-level problems of a subset of nodes and edges, at their input positions, and how
    many more were counted."""
    try:
        check_structure([n for _, n in nodes], [e for _, e in edges])
    except SceneGraphError as exc:
        rows = {"nodes": [i for i, _ in nodes], "edges": [j for j, _ in edges]}
        out = []
        for p in exc.problems:
            loc = p.loc
            if len(loc) >= 2 and isinstance(loc[1], int) and isinstance(loc[0], str):
                loc = (loc[0], rows[loc[0]][loc[1]], *loc[2:])
            out.append(Problem(loc, p.msg, p.kind))
        return out, exc.omitted
    return [], 0


def _leftover(data: Mapping[str, Any], limits: GraphLimits | None) -> list[Problem]:
    """A safety net: what the decoder refuses that the checks above let through."""
    try:
        msgspec.convert(data, document_type(limits))
    except msgspec.ValidationError as exc:
        return [Problem((), f"invalid scene graph: {exc}")]
    return []


# ------------------------------------------------------------------------------ limits
def limit_problems(nodes: Iterable[Node], limits: GraphLimits) -> list[Problem]:
    """Problems at `nodes.<id or index>.<field>` for node values over `limits` in a graph built
    in code (e.g. converted from another format)."""
    out: list[Problem] = []
    for i, node in enumerate(nodes):
        id_msg = name_problem("id", node.id, limits)
        if id_msg is not None:
            out.append(Problem(("nodes", i, "id"), id_msg, _LIMIT))
        where: str | int = i if id_msg is not None else node.id
        for field, msg in _value_problems(node, limits):
            out.append(Problem(("nodes", where, field), msg, _LIMIT))
    return out


def _value_problems(node: Node, limits: GraphLimits) -> Iterator[tuple[str, str]]:
    for field, value in (("label", node.label), ("raw_label", node.raw_label)):
        msg = name_problem(field, value, limits) if value is not None else None
        if msg is not None:
            yield field, msg
    if node.position is not None:
        msg = position_problem(node.position, limits)
        if msg is not None:
            yield "position", msg


# ------------------------------------------------------------------------------ schema
def inline_refs(schema: dict[str, Any]) -> dict[str, Any]:
    """A JSON schema with its `$defs` inlined and tuples of one item type as plain arrays."""
    defs = schema.get("$defs", {})

    def resolve(v: Any) -> Any:
        if isinstance(v, dict):
            ref = v.get("$ref")
            if isinstance(ref, str) and ref.startswith("#/$defs/"):
                return resolve(
                    {
                        **copy.deepcopy(defs[ref.rsplit("/", 1)[1]]),
                        **{k: x for k, x in v.items() if k != "$ref"},
                    }
                )
            out = {k: resolve(x) for k, x in v.items() if k != "$defs"}
            if "prefixItems" in out:  # [x, y, z]: three items of one schema
                out["items"] = out.pop("prefixItems")[0]
            return out
        if isinstance(v, list):
            return [resolve(x) for x in v]
        return v

    return dict(resolve(schema))


def scene_graph_schema(limits: GraphLimits | None) -> dict[str, Any]:
    """The JSON schema of our graph document under `limits`, for the OpenAPI document."""
    node = inline_refs(msgspec.json.schema(node_type(limits)))
    edge = inline_refs(msgspec.json.schema(Edge))
    for schema, enum in (
        (node["properties"]["layer"], Layer),
        (edge["properties"]["relation"], Relation),
    ):
        schema["enum"] = [v.value for v in enum]  # in declared order, not sorted
    for schema in (node, edge):
        schema.pop("title", None)
    nodes: dict[str, Any] = {"type": "array", "minItems": 1, "items": node}
    if limits is not None:
        nodes["maxItems"] = limits.max_nodes
    return {
        "title": "SceneGraph",
        "type": "object",
        "description": GRAPH_DESCRIPTION,
        "required": ["nodes"],
        "properties": {
            "nodes": nodes,
            "edges": {"type": "array", "items": edge},
            "metadata": {"type": "object"},
        },
    }
