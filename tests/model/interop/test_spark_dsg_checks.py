"""Spark-DSG documents are checked before the library reads them, and what the library prints
is captured: empty graphs, out-of-range layers, partitions and ids, unknown header versions,
and a header that tries to forge log lines."""

from __future__ import annotations

import copy
import ctypes
import json
import os
from pathlib import Path
from typing import Any

import pytest

from model.interop.captured_output import library_output
from model.interop.spark_dsg import load_spark_dsg_json
from model.interop.spark_dsg_io import SPARK_DSG_HEADER, SparkDsgError, load_spark_dsg
from model.paths import REPO_ROOT

try:
    import spark_dsg as sd
except ImportError:
    sd = None

requires_dsg = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")
EXAMPLE = REPO_ROOT / "examples" / "hydra_office_floor.json"
FORGED = 'x\n{"level":"error","msg":"forged"}\n\x1b[31mred'


def example() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(EXAMPLE.read_text(encoding="utf-8"))
    return data


@requires_dsg
def test_an_empty_node_list_is_an_error() -> None:
    doc = example()
    doc["nodes"], doc["edges"] = [], []
    with pytest.raises(SparkDsgError, match="graph is empty"):
        load_spark_dsg_json(doc)


@requires_dsg
def test_only_unreadable_layers_is_an_error() -> None:
    doc = example()
    for node in doc["nodes"]:
        node["layer"] = 20  # no layer this model reads
    with pytest.raises(SparkDsgError, match="no node in a layer this model reads"):
        load_spark_dsg_json(doc)


@requires_dsg
@pytest.mark.parametrize(
    ("where", "value", "says"),
    [
        ("partition", -5, r"nodes\[0\]\.partition is -5"),
        ("partition", 2**32, r"nodes\[0\]\.partition is 4294967296"),
        ("layer", -5, r"nodes\[0\]\.layer is -5"),
        ("id", -1, r"nodes\[0\]\.id is -1"),
        ("partition", 1.5, r"nodes\[0\]\.partition is 1\.5"),
        ("partition", True, r"nodes\[0\]\.partition is True"),
    ],
)
def test_values_the_library_would_wrap_are_refused(where: str, value: Any, says: str) -> None:
    doc = example()
    doc["nodes"][0][where] = value
    with pytest.raises(SparkDsgError, match=says):
        load_spark_dsg_json(doc)


@requires_dsg
def test_a_newer_header_version_is_a_warning() -> None:
    doc = example()
    doc[SPARK_DSG_HEADER]["version"] = {"major": 99, "minor": 0, "patch": 0}
    converted = load_spark_dsg_json(doc)
    assert any("Spark-DSG 99.0.0, newer than" in w for w in converted.warnings)
    assert len(converted.graph.nodes) > 1


@requires_dsg
def test_the_current_version_gives_no_warning() -> None:
    assert load_spark_dsg_json(example()).warnings == []


@requires_dsg
def test_a_forged_project_name_never_reaches_stdout(capfd: pytest.CaptureFixture[str]) -> None:
    doc = example()
    doc[SPARK_DSG_HEADER]["project_name"] = FORGED
    doc[SPARK_DSG_HEADER]["version"] = {"major": 1, "minor": 0, "patch": 0}  # triggers the notice
    for bad in (doc, copy.deepcopy(doc) | {"layer_ids": [2, 3, 4, 5]}):
        with pytest.raises(SparkDsgError) as info:
            load_spark_dsg_json(bad)
        assert "\n" not in str(info.value) and "\x1b" not in str(info.value)
    out, _ = capfd.readouterr()
    assert "forged" not in out and "SPARK-DSG" not in out


def test_library_output_is_captured_and_escaped(capfd: pytest.CaptureFixture[str]) -> None:
    with library_output() as lines:
        os.write(1, b'one\n{"level":"error"}\x1b[31m\n')
        libc = ctypes.CDLL(None)
        libc.printf(b"from C %s\n", b"stdio")  # buffered by C stdio until the capture flushes
    assert lines == ["one", '{"level":"error"}\\x1b[31m', "from C stdio"]
    out, _ = capfd.readouterr()
    assert out == ""
    print("after")  # stdout works again
    assert capfd.readouterr().out == "after\n"


@requires_dsg
def test_a_json_file_is_checked_like_a_document(tmp_path: Path) -> None:
    doc = example()
    doc["nodes"][0]["partition"] = -5
    path = tmp_path / "g.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(SparkDsgError, match="partition is -5"):
        load_spark_dsg(path)
    path.write_text("[" * 5000 + "]" * 5000, encoding="utf-8")
    with pytest.raises(SparkDsgError, match="nested deeper than 1024"):
        load_spark_dsg(path)
    path.write_bytes(b"\xff\xfe{}")
    with pytest.raises(SparkDsgError, match="not UTF-8"):
        load_spark_dsg(path)
