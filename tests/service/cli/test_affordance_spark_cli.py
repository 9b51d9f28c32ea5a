"""`ceci affordance|plan --format spark-dsg IN --out OUT`: the annotated Spark-DSG copy, run as
subprocesses, plus in-process errors."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from model.taxonomy.taxonomy import load_taxonomy
from service.cli.main import main
from tests.service.api.test_spark_dsg_api import OBJECTS, TASKS, category_of, hydra_document
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH, REPO_ROOT

try:
    import spark_dsg as sd
except ImportError:  # the optional extra is absent
    sd = None

pytestmark = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")


@dataclass(frozen=True)
class Runs:
    source: Path
    affordance_out: Path
    plan_out: Path
    auto_json: dict[str, Any]


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Runs:
    """Three subprocesses started together (each pays torch's import time), then awaited."""
    tmp = tmp_path_factory.mktemp("spark_cli")
    hydra_document(tmp)  # writes tmp/hydra.json
    source = tmp / "hydra.json"
    affordance_out, plan_out = tmp / "annotated.json", tmp / "planned.json"
    argvs = {
        "affordance": [
            "affordance",
            "--format",
            "spark-dsg",
            str(source),
            "--out",
            str(affordance_out),
        ],
        "plan": [
            "plan",
            "--format",
            "spark-dsg",
            str(source),
            TASKS["fabric"],
            "--start",
            "R(0)",
            "--out",
            str(plan_out),
        ],
        "auto": ["affordance", str(source), "--json"],
    }
    procs = {
        name: subprocess.Popen(
            [sys.executable, "-m", "service.cli.main", *argv, "--model-path", str(CHECKPOINT)],
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for name, argv in argvs.items()
    }
    out = {name: p.communicate(timeout=120) for name, p in procs.items()}
    for name, p in procs.items():
        assert p.returncode == 0, (name, out[name][1])
    return Runs(
        source,
        affordance_out,
        plan_out,
        json.loads(out["auto"][0]),
    )


def object_metadata(path: Path) -> dict[str, dict[str, Any]]:
    """NodeSymbol string → node metadata, for the object nodes of a saved DSG."""
    dsg = sd.DynamicSceneGraph.load(str(path))
    return {
        str(sd.NodeSymbol(c, i)): dict(dsg.get_node(sd.NodeSymbol(c, i)).attributes.metadata.get())
        for c, i in OBJECTS
    }


def test_affordance_out_annotates_every_object_with_its_distribution(runs: Runs) -> None:
    taxonomy = load_taxonomy()
    meta = object_metadata(runs.affordance_out)
    for symbol, m in meta.items():
        dist = m["affordance"]
        assert set(dist) == set(taxonomy.categories[category_of(symbol)].affordances)
        assert sum(dist.values()) == pytest.approx(1.0, abs=1e-4)
    assert {n["id"]: n["affordances"] for n in runs.auto_json["nodes"]} == {
        s: m["affordance"] for s, m in meta.items()
    }  # auto-detected input gives the same estimates as --format spark-dsg


def test_affordance_out_keeps_the_input_graph(runs: Runs) -> None:
    before = sd.DynamicSceneGraph.load(str(runs.source))
    after = sd.DynamicSceneGraph.load(str(runs.affordance_out))
    assert (after.num_nodes(), after.num_edges()) == (before.num_nodes(), before.num_edges())
    assert after.get_labelspace("OBJECTS").get_category(7) == "mug"
    assert "affordance" not in dict(
        before.get_node(sd.NodeSymbol("O", 0)).attributes.metadata.get()
    )


def test_plan_out_writes_the_plan_into_graph_metadata(runs: Runs) -> None:
    dsg = sd.DynamicSceneGraph.load(str(runs.plan_out))
    plan = dict(dsg.metadata.get())["plan"]
    assert plan["task"]["category"] == "fabric" and "affordances" not in plan
    assert plan["targets"] and all(category_of(t["id"]) == "fabric" for t in plan["targets"])
    annotated = {s for s, m in object_metadata(runs.plan_out).items() if "affordance" in m}
    assert annotated == {
        s for s in map(str, [sd.NodeSymbol(c, i) for c, i in OBJECTS]) if category_of(s) == "fabric"
    }


def test_out_with_our_graph_format_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["affordance", str(EXAMPLE_GRAPH), "--out", str(tmp_path / "x.json")]
    assert main([*argv, "--model-path", str(CHECKPOINT)]) == 2
    assert "--format spark-dsg" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_malformed_spark_dsg_file_is_exit_2_naming_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    doc = hydra_document(tmp_path)
    del doc["edges"]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc), encoding="utf-8")
    argv = ["affordance", "--format", "spark-dsg", str(bad), "--model-path", str(CHECKPOINT)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not a usable Spark-DSG graph" in err and "'edges' not found" in err


def test_spark_dsg_without_the_extra_is_exit_2_naming_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    hydra_document(tmp_path)
    monkeypatch.setitem(sys.modules, "spark_dsg", None)
    argv = ["affordance", "--format", "spark-dsg", str(tmp_path / "hydra.json")]
    assert main([*argv, "--model-path", str(CHECKPOINT)]) == 2
    assert "ceci-planner[hydra]" in capsys.readouterr().err
