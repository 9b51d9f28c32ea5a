"""Checks of a saved Spark-DSG JSON document before the library reads it: what it would wrap
around (unsigned layer, partition and id fields), an empty graph, and the header's version."""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

from model.interop.captured_output import printable

_UINT32 = (1 << 32) - 1
_UINT64 = (1 << 64) - 1
_MAX_RANGE_PROBLEMS = 20


def range_problems(doc: Mapping[str, Any]) -> list[str]:
    """An empty `nodes` list, and layers, partitions and ids Spark-DSG would wrap around."""
    nodes = doc.get("nodes")
    if isinstance(nodes, list) and not nodes:
        return ["graph is empty: 'nodes' is an empty list; at least one node is required"]
    out: list[str] = []

    def check(value: Any, limit: int, where: str) -> None:
        if len(out) < _MAX_RANGE_PROBLEMS and (
            isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= limit
        ):
            shown = repr(value)[:40]
            out.append(f"{where} is {shown}; expected an integer in [0, {limit}]")

    for i, node in enumerate(nodes if isinstance(nodes, list) else []):
        if isinstance(node, Mapping):
            check(node.get("layer", 0), _UINT32, f"nodes[{i}].layer")
            check(node.get("partition", 0), _UINT32, f"nodes[{i}].partition")
            check(node.get("id", 0), _UINT64, f"nodes[{i}].id")
    for i, key in enumerate(doc.get("layer_keys") or []):
        if isinstance(key, Mapping):
            check(key.get("layer", 0), _UINT32, f"layer_keys[{i}].layer")
            check(key.get("partition", 0), _UINT32, f"layer_keys[{i}].partition")
    edges = doc.get("edges")
    for i, edge in enumerate(edges if isinstance(edges, list) else []):
        if isinstance(edge, Mapping):
            check(edge.get("source", 0), _UINT64, f"edges[{i}].source")
            check(edge.get("target", 0), _UINT64, f"edges[{i}].target")
        if len(out) >= _MAX_RANGE_PROBLEMS:
            break
    return out


def _version_tuple(value: Any) -> tuple[int, int, int] | None:
    if not isinstance(value, Mapping):
        return None
    parts = [value.get(k) for k in ("major", "minor", "patch")]
    if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in parts):
        return None
    return (parts[0], parts[1], parts[2])  # type: ignore[return-value]


def header_warnings(header: Any, library: str, what: str, header_key: str) -> list[str]:
    """A warning when the header's version is malformed or newer than `library` (the installed
    Spark-DSG's version, e.g. "1.1.3")."""
    if not isinstance(header, Mapping):
        return []
    ours = tuple(int(p) for p in re.findall(r"\d+", library)[:3])
    given = _version_tuple(header.get("version"))
    if given is None:
        return [
            f"{what}: the {header_key} version is not {{major, minor, patch}} integers "
            f"({printable(repr(header.get('version')))}); read as Spark-DSG {library} reads it"
        ]
    if given > ours:
        shown = ".".join(map(str, given))
        return [
            f"{what}: written by Spark-DSG {shown}, newer than this server's {library}; "
            "what the newer encoding adds may be misread or dropped"
        ]
    return []
