"""The registry of graph formats: names, lookups, detection, the fast path's markers, reading."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import msgspec
import pytest

from model.graph.document import document_type
from model.graph.errors import GraphTooLargeError
from model.graph.types import GraphLimits
from model.interop import formats
from model.interop.spark_dsg import SparkDsgInput
from tests.model.graph.test_scene_graph import small_graph
from tests.model.interop.test_spark_dsg import requires_dsg
from tests.service.support import REPO_ROOT

HYDRA_EXAMPLE = REPO_ROOT / "service" / "api" / "examples" / "hydra_office_floor.json"


def hydra_document() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(HYDRA_EXAMPLE.read_text(encoding="utf-8"))
    return data


def test_the_lists_every_entry_point_offers() -> None:
    assert [f.name for f in formats.served()] == ["scene_graph", "spark_dsg"]
    assert [f.cli_name for f in formats.importable()] == ["mp3d", "spark-dsg", "node-link"]
    assert formats.FORMATS[0] is formats.DEFAULT is formats.SCENE_GRAPH
    assert len({f.name for f in formats.FORMATS}) == len(formats.FORMATS)


@pytest.mark.parametrize("name", ["spark_dsg", "spark-dsg"])
def test_get_takes_either_spelling(name: str) -> None:
    assert formats.get(name) is formats.SPARK_DSG


def test_get_refuses_an_unknown_name() -> None:
    with pytest.raises(KeyError):
        formats.get("obj")


@pytest.mark.parametrize(
    ("data", "expected"),
    [
        (small_graph(), "scene_graph"),
        ({**small_graph(), "SPARK_DSG_header": {}}, "spark_dsg"),
        ({"layer_ids": [2], "nodes": [{"id": 1, "attributes": {}}]}, "spark_dsg"),
        ({"layer_ids": [2], "nodes": [{"id": "a"}]}, "scene_graph"),  # no attributes: ours
        ([1, 2], "scene_graph"),
    ],
)
def test_detect(data: Any, expected: str) -> None:
    assert formats.detect(data).name == expected


def test_detect_file(tmp_path: Path) -> None:
    ours, dsg, binary, broken = (tmp_path / n for n in ("g.json", "d.json", "d.sparkdsg", "x.json"))
    ours.write_text(json.dumps(small_graph()))
    dsg.write_text(json.dumps(hydra_document()))
    binary.write_bytes(b"\x00\x01")
    broken.write_text("{not json")
    assert [formats.detect_file(p).name for p in (ours, dsg, binary, broken)] == [
        "scene_graph",
        "spark_dsg",
        "spark_dsg",
        "scene_graph",  # our reader says why it is not JSON
    ]
    assert formats.detect_file(tmp_path / "missing.json") is formats.DEFAULT


def test_a_format_claims_nothing_without_its_markers() -> None:
    claimed = {"spark_dsg": [hydra_document(), {"layer_ids": [], "nodes": []}]}
    for fmt in formats.served():
        for data in claimed.get(fmt.name, []):
            assert fmt.claims is not None and fmt.claims(data)
            stripped = formats.without_markers(data, [fmt])
            assert not fmt.claims(stripped) and formats.detect(stripped) is formats.DEFAULT


@pytest.mark.parametrize("key", ["SPARK_DSG_header", "layer_ids"])
def test_the_fast_path_defers_on_any_marker(key: str) -> None:
    decoder = msgspec.json.Decoder(formats.marked_document_type(None))
    marked = decoder.decode(json.dumps({**small_graph(), key: {}}).encode())
    plain = decoder.decode(json.dumps(small_graph()).encode())
    assert formats.is_marked(marked) and not formats.is_marked(plain)
    ours = msgspec.json.Decoder(document_type(None)).decode(json.dumps(small_graph()).encode())
    assert plain.nodes == ours.nodes and plain.edges == ours.edges


def test_our_format_reads_under_the_limits() -> None:
    assert formats.SCENE_GRAPH.read is not None
    read = formats.SCENE_GRAPH.read(small_graph(), None)
    assert read.origin is None and len(read.graph) == len(small_graph()["nodes"])
    with pytest.raises(GraphTooLargeError):
        formats.SCENE_GRAPH.read(small_graph(), GraphLimits(max_nodes=2))


@requires_dsg
def test_spark_dsg_reads_a_document_and_keeps_its_dsg() -> None:
    assert formats.SPARK_DSG.read is not None
    read = formats.SPARK_DSG.read(hydra_document(), None)
    assert isinstance(read.origin, SparkDsgInput)
    assert read.graph is read.origin.converted.graph
    assert {n.id for n in read.graph.nodes} >= set(read.origin.converted.id_map)
    with pytest.raises(GraphTooLargeError):  # the document's node count, before reading
        formats.SPARK_DSG.read(hydra_document(), GraphLimits(max_nodes=2))


def test_layer_counts() -> None:
    data = small_graph()
    graph = formats.SCENE_GRAPH.read(data, None).graph  # type: ignore[misc]
    layers = [n["layer"] for n in data["nodes"]]
    adjacent = [e for e in data["edges"] if e.get("relation") == "adjacent"]
    assert formats.layer_counts(graph) == {
        **{f"{layer}s": layers.count(layer) for layer in ("building", "room", "place", "object")},
        "adjacency edges": len(adjacent),
    }
