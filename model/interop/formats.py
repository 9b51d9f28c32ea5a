"""The registry of graph formats: what the API's `graph_format`, the CLI's `--format` and
`ceci import --from` offer, and how each format is read and recognised."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Any, Protocol

import msgspec
import orjson

from model.graph.document import document_type
from model.graph.scene_graph import Layer, SceneGraph
from model.graph.types import GraphLimits
from model.interop import mp3d, node_link, spark_dsg, spark_dsg_export, spark_dsg_io
from model.taxonomy.label_space import LabelSpace
from model.taxonomy.raw_mapping import RawMapping


@dataclass(frozen=True, slots=True)
class ReadGraph:
    """A request's graph as read, and the format's own graph it came from (for `annotate`)."""

    graph: SceneGraph
    origin: Any = None


@dataclass(frozen=True, slots=True)
class ImportOptions:
    """What `ceci import` gives each format's `load`: the raw-label mapping (None: the shipped
    one), the label space of semantic-label ids, and options by name."""

    mapping: RawMapping | None = None
    options: Mapping[str, Any] = field(default_factory=dict)
    label_space: LabelSpace | None = None


class Reader(Protocol):
    """A served format's reader: a request's graph under the limits; `label_space` names
    semantic-label ids where the format has them."""

    def __call__(
        self, source: Any, limits: GraphLimits | None, label_space: LabelSpace | None = None, /
    ) -> ReadGraph: ...


Annotate = Callable[[Any, Path, Sequence[Mapping[str, Any]], Mapping[str, Any] | None], Path]


def layer_counts(graph: SceneGraph) -> dict[str, Any]:
    """Nodes per layer and `adjacent` edges: what `ceci import` prints by default."""
    out: dict[str, Any] = {layer.value + "s": len(graph.nodes_in(layer)) for layer in Layer}
    out["adjacency edges"] = len(graph.adjacent_edges())
    return out


@dataclass(frozen=True, slots=True)
class GraphFormat:
    """One graph format: its name, readers and how to recognise it."""

    name: str  # as the API spells it; the CLI writes "_" as "-" (`cli_name`)
    title: str  # in messages: "a usable {title} graph"
    # A request's graph (parsed JSON, or a path where not `reads_json`) under the limits.
    read: Reader | None = None
    # `ceci import`: the input (parsed JSON, or a path where not `reads_json`) as our graph.
    load: Callable[[Any, ImportOptions], SceneGraph] | None = None
    reads_json: bool = True  # the CLI hands the readers parsed JSON, else the file's path
    claims: Callable[[Any], bool] | None = None
    markers: tuple[str, ...] = ()  # top-level keys that may mean this format
    suffixes: tuple[str, ...] = ()  # file suffixes that mean this format
    expected: str = ""  # what a document of the format is, for a mismatch error
    extra_module: str | None = None  # the optional package its readers need
    errors: tuple[type[Exception], ...] = ()  # what `load` raises for bad input
    summary: Callable[[SceneGraph], dict[str, Any]] = layer_counts  # `ceci import`'s counts
    annotate: Annotate | None = None  # write a copy of the input with the results (`--out`)

    @property
    def cli_name(self) -> str:
        return self.name.replace("_", "-")


# ------------------------------------------------------------------------------ the entries
def _read_ours(
    data: Any, limits: GraphLimits | None, label_space: LabelSpace | None = None
) -> ReadGraph:
    return ReadGraph(SceneGraph.from_dict(data, limits))  # labels are names: no label space


def _read_spark_dsg(
    source: Any, limits: GraphLimits | None, label_space: LabelSpace | None = None
) -> ReadGraph:
    read = spark_dsg.read_spark_dsg_input(source, limits, label_space)
    return ReadGraph(read.converted.graph, read)


def _load_spark_dsg(path: Any, options: ImportOptions) -> SceneGraph:
    return spark_dsg.load_spark_dsg_json(path, options.mapping, options.label_space).graph


def _load_house(path: Any, options: ImportOptions) -> SceneGraph:
    known = {f.name for f in fields(mp3d.Mp3dImportConfig)}
    config = mp3d.Mp3dImportConfig(**{k: v for k, v in options.options.items() if k in known})
    return mp3d.load_mp3d_house(path, config, options.mapping)


def _house_counts(graph: SceneGraph) -> dict[str, Any]:
    c = graph.metadata["mp3d_counts"]
    return {
        "rooms": c["rooms"],
        "objects mapped": c["objects_mapped"],
        "objects unknown": c["objects_unknown"],
        "objects dropped": c["objects_dropped"],
        "objects without category": c["objects_without_category"],
        "adjacency edges": c["adjacent_edges"],
    }


def _load_node_link(data: Any, options: ImportOptions) -> SceneGraph:
    return node_link.from_node_link(data)


SCENE_GRAPH = GraphFormat("scene_graph", "scene graph", read=_read_ours)
MP3D = GraphFormat(
    "mp3d",
    "Matterport3D house",
    load=_load_house,
    reads_json=False,
    suffixes=(".house",),
    extra_module="spark_dsg",
    errors=(mp3d.Mp3dHouseError,),
    summary=_house_counts,
)
SPARK_DSG = GraphFormat(
    "spark_dsg",
    "Spark-DSG",
    read=_read_spark_dsg,
    load=_load_spark_dsg,
    reads_json=False,
    claims=spark_dsg_io.is_spark_dsg_document,
    markers=(spark_dsg_io.SPARK_DSG_HEADER, spark_dsg_io.LEGACY_KEY),
    suffixes=(".sparkdsg",),
    expected=(
        "a saved Spark-DSG document: expected an object with a "
        f"'{spark_dsg_io.SPARK_DSG_HEADER}' key and a 'nodes' list, as DynamicSceneGraph.save "
        "writes"
    ),
    extra_module="spark_dsg",
    errors=(spark_dsg_io.SparkDsgError,),
    annotate=spark_dsg_export.write_annotated_copy,
)
NODE_LINK = GraphFormat(
    "node_link", "networkx node-link", load=_load_node_link, errors=(node_link.NodeLinkError,)
)
# Our JSON first: the default. This order is the order of every list of formats.
FORMATS: tuple[GraphFormat, ...] = (SCENE_GRAPH, MP3D, SPARK_DSG, NODE_LINK)
DEFAULT = SCENE_GRAPH


# ------------------------------------------------------------------------------ lookups
def served() -> tuple[GraphFormat, ...]:
    """The formats a request's graph may be in."""
    return tuple(f for f in FORMATS if f.read is not None)


def importable() -> tuple[GraphFormat, ...]:
    """The formats `ceci import` converts."""
    return tuple(f for f in FORMATS if f.load is not None)


def get(name: str) -> GraphFormat:
    """The format named `name` (API or CLI spelling); KeyError when none is."""
    for f in FORMATS:
        if name in (f.name, f.cli_name):
            return f
    raise KeyError(name)


def detect(data: Any) -> GraphFormat:
    """The served format that claims parsed JSON `data`, else ours."""
    for f in served():
        if f.claims is not None and f.claims(data):
            return f
    return DEFAULT


def detect_file(path: Path) -> GraphFormat:
    """The served format of a file: by its suffix, else as `detect` finds its JSON (ours when
    it is not readable JSON: our reader then says why)."""
    for f in served():
        if path.suffix in f.suffixes:
            return f
    try:
        data = orjson.loads(path.read_bytes())
    except (OSError, orjson.JSONDecodeError):
        return DEFAULT
    return detect(data)


def without_markers(data: Mapping[str, Any], formats: Iterable[GraphFormat]) -> dict[str, Any]:
    """`data` less the top-level keys that mark `formats` (so that none of them claims it)."""
    keys = {k for f in formats for k in f.markers}
    return {k: v for k, v in data.items() if k not in keys}


# ------------------------------------------------------------------------------ the fast path
_ABSENT = msgspec.UNSET


def _markers() -> tuple[str, ...]:
    return tuple(dict.fromkeys(k for f in served() for k in f.markers))


@lru_cache(maxsize=8)
def marked_document_type(limits: GraphLimits | None) -> type[msgspec.Struct]:
    """`document_type(limits)` plus one field per marker key of the other served formats, which
    says only whether the key is present (`is_marked`)."""
    extra = [
        (f"marker_{i}", Any, msgspec.field(default=_ABSENT, name=key))
        for i, key in enumerate(_markers())
    ]
    return msgspec.defstruct(
        "MarkedSceneGraphDocument", extra, bases=(document_type(limits),), module=__name__
    )


def is_marked(doc: Any) -> bool:
    """Whether a decoded `marked_document_type` struct has a marker key: it may be another
    format, so `detect` must decide on the parsed JSON."""
    return any(getattr(doc, f"marker_{i}") is not _ABSENT for i in range(len(_markers())))
