"""Spark-DSG (Hydra) graph files: reading them, checked, into a `DynamicSceneGraph`; saving."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import Any

import orjson

from model.interop.captured_output import library_output, printable
from model.interop.extras import import_extra
from model.interop.spark_dsg_checks import header_warnings, range_problems

SPARK_DSG_HEADER = "SPARK_DSG_header"
LEGACY_KEY = "layer_ids"  # a top-level key of files saved before Spark-DSG 1.1
SAVE_SUFFIXES = (".json", ".sparkdsg", ".bson", "")


class SparkDsgError(ValueError):
    """A Spark-DSG document or annotation is invalid; lists every problem found."""

    def __init__(self, problems: list[str]):
        self.problems = list(problems)
        super().__init__("; ".join(self.problems))


def import_spark_dsg(feature: str = "Spark-DSG conversion") -> ModuleType:
    """Import `spark_dsg`, or raise `MissingExtraError` naming the extra."""
    return import_extra(feature)


def is_spark_dsg_document(data: Any) -> bool:
    """Whether a parsed JSON value looks like a saved Spark-DSG graph."""
    if not isinstance(data, Mapping):
        return False
    if SPARK_DSG_HEADER in data:
        return True
    nodes = data.get("nodes")
    return (
        LEGACY_KEY in data
        and isinstance(nodes, list)
        and all(isinstance(n, Mapping) and "attributes" in n for n in nodes)
    )


@dataclass(slots=True)
class LoadedDsg:
    """A `DynamicSceneGraph` as read, and the warnings of reading it (header, library output)."""

    dsg: Any
    warnings: list[str] = field(default_factory=list)


def load_spark_dsg(source: str | os.PathLike[str] | bytes | Mapping[str, Any]) -> LoadedDsg:
    """Read a Spark-DSG graph from a file path, JSON text, a parsed JSON document or binary
    bytes, checked. Raises SparkDsgError or MissingExtraError."""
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


def _library_load(load: Callable[[], Any], what: str, warnings: list[str]) -> LoadedDsg:
    """Run Spark-DSG's loader with its stdout captured (as warnings)."""
    with library_output() as printed:
        try:
            dsg = load()
        except (RuntimeError, ValueError) as exc:
            raise SparkDsgError(
                [f"{what}: not a readable Spark-DSG graph ({printable(str(exc))})"]
            ) from exc
    return LoadedDsg(dsg, warnings + [f"Spark-DSG said: {line}" for line in printed])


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
