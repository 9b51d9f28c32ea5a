"""`ceci serve|affordance|plan`: run as subprocesses on the example graph, plus in-process errors."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from service.cli.main import main
from service.cli.plan import parse_start
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH, REPO_ROOT

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@dataclass(frozen=True)
class Run:
    returncode: int
    stdout: str
    stderr: str


@dataclass(frozen=True)
class Runs:
    affordance: Run
    plan_png: Run
    plan_error: Run
    png: Path


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> Runs:
    """The subprocess runs, started together (each pays torch's import time) and awaited."""
    png = tmp_path_factory.mktemp("cli") / "plan.png"
    graph = str(EXAMPLE_GRAPH)
    argvs = {
        "affordance": ["affordance", graph],
        "plan_png": [
            "plan",
            graph,
            "fetch a chair to drag",
            "--start",
            "corridor",
            "--png",
            str(png),
        ],
        "plan_error": ["plan", graph, "fetch a chair to drag", "--start", "lobby"],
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
    done: dict[str, Run] = {}
    for name, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=300)
        done[name] = Run(proc.returncode, stdout, stderr)
    return Runs(png=png, **done)


def test_affordance_prints_a_table(runs: Runs) -> None:
    proc = runs.affordance
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].split()[:5] == ["id", "label", "room", "category", "source"]
    rows = {line.split()[0]: line.split() for line in lines[1:-1]}
    assert rows["chair_1"][1:5] == ["chair", "office", "chair", "label"]  # an "office chair"
    assert rows["towel_1"][1:4] == ["fabric", "kitchen", "fabric"]
    probs = [float(v) for v in rows["chair_1"][6:11:2]]  # the distribution, best first
    assert sorted(probs, reverse=True) == probs and sum(probs) == pytest.approx(1.0, abs=0.02)
    success = rows["chair_1"][11::2], [float(v) for v in rows["chair_1"][12::2]]
    assert success[0] == rows["chair_1"][5:11:2] and all(0 <= p <= 1 for p in success[1])
    assert "desk_1" not in rows  # desks have no affordance category
    assert lines[-1].startswith(f"{len(rows)} object(s); model ")


def run_in_process(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """Run `ceci ARGS` in this interpreter (torch is already imported, so it is fast)."""
    code = main([*args, "--model-path", str(CHECKPOINT)])
    out, err = capsys.readouterr()
    return code, out, err


def test_affordance_json_is_the_http_body(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_in_process(capsys, "affordance", str(EXAMPLE_GRAPH), "--json")
    assert code == 0
    body = json.loads(out)
    assert set(body) == {"nodes", "rooms", "model", "warnings"}
    assert [n["id"] for n in body["nodes"]][:3] == ["chair_1", "chair_2", "bin_1"]


def test_plan_prints_targets_and_room_order_and_draws_a_png(runs: Runs) -> None:
    proc, png = runs.plan_png, runs.png
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    assert out.startswith('task: chair → dragged ("fetch a chair to drag")')
    targets = out.split("targets:\n")[1].split("\n\n")[0].splitlines()
    assert targets[0].split() == ["#", "id", "room", "p(dragged)", "travel", "cost", "score"]
    assert [row.split()[0] for row in targets[1:]] == [str(i) for i in range(1, len(targets))]
    rooms = out.split("room order:\n")[1].split("\n\n")[0].splitlines()
    assert rooms[0].split()[-2:] == ["observed", "candidates"]
    # Rooms with chairs show how many; the others may hold unseen ones.
    with_chairs = {row.split()[1] for row in rooms[1:] if row.split()[-1] != "0"}
    assert with_chairs == {"office", "kitchen", "meeting_room"}
    assert "success probability:" in out and f"wrote {png}" in out
    assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000


def test_plan_json_from_a_position(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, _ = run_in_process(
        capsys,
        "plan",
        str(EXAMPLE_GRAPH),
        "chair:stepped",
        "--start",
        "6,5,0",
        "--json",
        "--max-targets",
        "2",
    )
    assert code == 0
    body = json.loads(out)
    assert body["task"] == {"category": "chair", "affordance": "stepped", "text": "chair:stepped"}
    assert len(body["targets"]) == 2
    assert {"targets", "room_order", "affordances", "unreachable"} <= set(body)


def test_plan_error_exits_2_with_a_message_and_no_traceback(runs: Runs) -> None:
    proc = runs.plan_error
    assert proc.returncode == 2
    assert proc.stderr.startswith("ceci plan: ") and "lobby" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["affordance", "missing.json"], "cannot read 'missing.json'"),
        (["plan", "{graph}", "juggle the printer", "--start", "corridor"], "Supported categories"),
        (["plan", "{graph}", "drag a chair", "--start", "1,2,nan"], "finite"),
        (["plan", "{graph}", "drag a chair", "--start", "corridor", "--visited", "attic"], "attic"),
        (["affordance", "{bad_json}"], "not valid JSON"),
        (["affordance", "{bad_graph}"], "nodes.chair_1.layer"),
        (["serve", "--model-path", "{missing}"], "not found"),
        (["serve", "--port", "99999"], "port"),
    ],
)
def test_cli_errors_exit_2_naming_the_problem(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"nodes": [', encoding="utf-8")
    bad_graph = tmp_path / "bad_graph.json"
    bad_graph.write_text(
        json.dumps({"nodes": [{"id": "chair_1", "layer": "furniture", "label": "chair"}]}),
        encoding="utf-8",
    )
    subs = {
        "{graph}": str(EXAMPLE_GRAPH),
        "{bad_json}": str(bad_json),
        "{bad_graph}": str(bad_graph),
        "{missing}": str(tmp_path / "missing.pt"),
    }
    args = [subs.get(a, a) for a in argv]
    if "--model-path" not in args:
        args += ["--model-path", str(CHECKPOINT)]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"ceci {argv[0]}: error: ") and needle in err
    assert "Traceback" not in err


def test_plan_png_that_cannot_be_written_is_a_failure_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    png = blocker / "p.png"  # its folder cannot be created: a file is in the way
    args = ["plan", str(EXAMPLE_GRAPH), "drag a chair", "--start", "corridor", "--png", str(png)]
    code, _, err = run_in_process(capsys, *args)
    assert code == 1
    assert err.startswith("ceci plan: error: cannot write ") and "is not a folder" in err


def _plan_json(capsys: pytest.CaptureFixture[str], *extra: str) -> dict[str, Any]:
    code, out, err = run_in_process(capsys, *extra, "--start", "corridor", "--json")
    assert code == 0, err
    body: dict[str, Any] = json.loads(out)
    return body


def test_visited_before_the_positionals_takes_one_value(capsys: pytest.CaptureFixture[str]) -> None:
    """`--visited office GRAPH TASK` used to swallow GRAPH and TASK as room ids."""
    plain = _plan_json(capsys, "plan", str(EXAMPLE_GRAPH), "fetch a chair to drag")
    body = _plan_json(
        capsys, "plan", "--visited", "office", str(EXAMPLE_GRAPH), "fetch a chair to drag"
    )
    rooms = [r["room"] for r in body["room_order"]]
    assert "office" in [r["room"] for r in plain["room_order"]]
    assert rooms and "office" not in rooms


def test_excluded_takes_comma_separated_ids_and_repeats(
    capsys: pytest.CaptureFixture[str],
) -> None:
    graph, task = str(EXAMPLE_GRAPH), "fetch a chair to drag"
    plain = _plan_json(capsys, "plan", graph, task, "--max-targets", "5")
    top = [t["id"] for t in plain["targets"]]
    excluded = top[:3]
    body = _plan_json(
        capsys,
        "plan",
        "--excluded",
        f"{excluded[0]},{excluded[1]}",
        graph,
        task,
        "--excluded",
        excluded[2],
        "--max-targets",
        "5",
    )
    ids = [t["id"] for t in body["targets"]]
    assert ids and not set(ids) & set(excluded)


@pytest.mark.parametrize(
    ("text", "expected"),
    [("corridor", "corridor"), ("1,2.5,-3", (1.0, 2.5, -3.0)), ("a,b,c", "a,b,c")],
)
def test_parse_start(text: str, expected: object) -> None:
    assert parse_start(text) == expected


@pytest.mark.parametrize("command", ["serve", "affordance", "plan"])
def test_command_modules_import_no_torch(command: str) -> None:
    # Registering a command must stay cheap: torch loads only when the command runs.
    code = (
        f"import sys, service.cli.{command}; "
        "print([m for m in ('torch', 'fastapi', 'matplotlib', 'uvicorn') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize(
    ("env", "edit", "needle"),
    [
        (
            {},
            {"label": "c" * 300},
            "nodes.chair_1.label: label is 300 characters long; at most 256",
        ),
        ({"CECI_MAX_NAME_CHARS": "5"}, {}, "at most 5 are accepted (CECI_MAX_NAME_CHARS)"),
        ({"CECI_MAX_COORDINATE_M": "1"}, {}, "beyond ±1 m (CECI_MAX_COORDINATE_M)"),
        ({"CECI_MAX_NODES": "3"}, {}, "at most 3 are accepted (CECI_MAX_NODES)"),
        ({}, {"id": "chair\n1"}, "control character U+000A"),
    ],
)
def test_cli_graphs_get_the_service_checks_and_limits(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    env: dict[str, str],
    edit: dict[str, str],
    needle: str,
) -> None:
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    graph = json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8"))
    next(n for n in graph["nodes"] if n["id"] == "chair_1").update(edit)
    path = tmp_path / "graph.json"
    path.write_text(json.dumps(graph), encoding="utf-8")
    assert main(["affordance", str(path), "--model-path", str(CHECKPOINT)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ceci affordance: ") and needle in err, err
