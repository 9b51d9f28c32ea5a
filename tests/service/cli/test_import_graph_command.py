"""`ceci import --from mp3d|spark-dsg|node-link`: writes our graph JSON and prints counts."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from model.graph.scene_graph import Layer, SceneGraph
from model.interop.node_link import to_node_link
from service.cli.main import main
from tests.model.interop.test_mp3d import write_house
from tests.model.interop.test_spark_dsg import hydra_dsg, our_graph, requires_dsg

MAPPING_TSV = "raw_name\tclass\taffordances\tnote\noffice chair\tchair\t\t\nwall\tdrop\t\t\n"


@requires_dsg
def test_import_mp3d_writes_graph_and_prints_counts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    house = write_house(tmp_path / "tiny.house", 0.05)
    mapping = tmp_path / "mapping.tsv"
    mapping.write_text(MAPPING_TSV)
    out = tmp_path / "out" / "graph.json"
    rc = main(
        ["import", "--from", "mp3d", str(house), "--out", str(out), "--mapping", str(mapping)]
    )
    printed = capsys.readouterr().out
    assert rc == 0
    g = SceneGraph.from_dict(json.loads(out.read_text()))
    assert len(g.nodes_in(Layer.ROOM)) == 3
    assert g.metadata["mp3d_counts"]["objects_dropped"] == 1  # the wall ('remove' is kept here)
    for fragment in ("rooms 3", "objects mapped 3", "objects dropped 1", "adjacency edges 1"):
        assert fragment in printed


@requires_dsg
def test_import_spark_dsg_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = tmp_path / "hydra.json"
    hydra_dsg().save(str(src), False)
    out = tmp_path / "graph.json"
    assert main(["import", "--from", "spark-dsg", str(src), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    g = SceneGraph.from_dict(json.loads(out.read_text()))
    assert {n.id for n in g.nodes_in(Layer.OBJECT)} == {"O(0)", "O(1)", "O(2)"}
    assert "rooms 2" in printed and "adjacency edges 2" in printed and "warning:" in printed


def test_import_node_link(tmp_path: Path) -> None:
    src = tmp_path / "nl.json"
    src.write_text(json.dumps(to_node_link(our_graph({}))))
    out = tmp_path / "graph.json"
    assert main(["import", "--from", "node-link", str(src), "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == our_graph({}).to_dict()


@pytest.mark.parametrize("fmt", ["mp3d", "spark-dsg", "node-link"])
def test_import_missing_input_fails_with_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fmt: str
) -> None:
    out = tmp_path / "graph.json"
    rc = main(["import", "--from", fmt, str(tmp_path / "missing.file"), "--out", str(out)])
    assert rc == 2
    assert "missing.file" in capsys.readouterr().err
    assert not out.exists()
