"""`--labelspace FILE` on the commands that read graphs (`ceci plan`, `ceci affordance`,
`ceci import`), its `CECI_LABELSPACE` default, and bad files as exit 2 naming the line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from service.cli.main import main
from tests.model.interop import apartment

try:
    import spark_dsg as sd
except ImportError:
    sd = None

pytestmark = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")

CHAIRS = {"O(0)", "O(1)", "O(2)"}
GRAPH, SPACE = str(apartment.GRAPH_FILE), str(apartment.LABEL_SPACE_FILE)


@pytest.fixture(autouse=True)
def no_configured_label_space(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CECI_LABELSPACE", raising=False)


def plan_json(capsys: pytest.CaptureFixture[str], *extra: str) -> tuple[dict, str]:  # type: ignore[type-arg]
    argv = ["plan", "--format", "spark-dsg", GRAPH, "a chair to drag", "--start", "R(0)", "--json"]
    assert main([*argv, *extra]) == 0
    out, err = capsys.readouterr()
    return json.loads(out), err


def test_plan_with_labelspace_targets_a_chair(capsys: pytest.CaptureFixture[str]) -> None:
    body, err = plan_json(capsys, "--labelspace", SPACE)
    assert body["targets"][0]["id"] in CHAIRS
    assert "semantic_label" not in err


def test_plan_takes_ceci_labelspace_when_no_flag(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CECI_LABELSPACE", SPACE)
    body, _ = plan_json(capsys)
    assert body["targets"][0]["id"] in CHAIRS


def test_plan_without_labelspace_warns_once_naming_the_option(
    capsys: pytest.CaptureFixture[str],
) -> None:
    body, _ = plan_json(capsys)
    assert not ({t["id"] for t in body["targets"]} & CHAIRS)
    about = [w for w in body["warnings"] if "semantic_label" in w]
    assert len(about) == 1 and "--labelspace FILE" in about[0] and "CECI_LABELSPACE" in about[0]


def test_affordance_with_labelspace_labels_the_objects(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["affordance", "--format", "spark-dsg", GRAPH, "--labelspace", SPACE, "--json"]
    assert main(argv) == 0
    labels = {n["id"]: n["label"] for n in json.loads(capsys.readouterr().out)["nodes"]}
    assert {i for i, label in labels.items() if label == "chair"} == CHAIRS


def test_import_with_labelspace_names_the_objects(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "graph.json"
    argv = ["import", "--from", "spark-dsg", GRAPH, "--out", str(out), "--labelspace", SPACE]
    assert main(argv) == 0
    graph = json.loads(out.read_text(encoding="utf-8"))
    labels = sorted(n["label"] for n in graph["nodes"] if n["layer"] == "object")
    assert labels == ["chair"] * 3 + ["lamp"] * 2 + ["table"] * 2


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("label_names:\n  - {label: 7, name: chair}\n  - {label: 7, name: seat}\n", "line 3"),
        ("label_names: 5\n", "must be a list"),
        (None, "no such file"),
    ],
)
def test_bad_labelspace_exits_2_naming_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str | None, fragment: str
) -> None:
    bad = tmp_path / "bad.yaml"
    if text is not None:
        bad.write_text(text, encoding="utf-8")
    for argv in (
        ["plan", GRAPH, "a chair to drag", "--start", "R(0)"],
        ["affordance", GRAPH],
        ["import", "--from", "spark-dsg", GRAPH, "--out", str(tmp_path / "g.json")],
    ):
        assert main([*argv, "--labelspace", str(bad)]) == 2
        err = capsys.readouterr().err
        assert "--labelspace" in err and str(bad) in err and fragment in err
