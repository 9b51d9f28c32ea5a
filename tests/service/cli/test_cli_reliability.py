"""The CLI never lies and never prints a traceback: bad files are one error line with exit 2,
every `--out` is checked before the work and after writing, the service's limits apply, and
what reaches the terminal is escaped."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from service.cli.common import terminal_safe
from service.cli.main import main
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH, REPO_ROOT

SPARK_EXAMPLE = REPO_ROOT / "examples" / "hydra_office_floor.json"


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def model(*args: str) -> list[str]:
    return [*args, "--model-path", str(CHECKPOINT)]


BAD_FILES = {
    "not-utf8": (b'\xff\xfe{"nodes": []}', "is not UTF-8 text (byte 0)"),
    "deep": (b"[" * 100_000 + b"]" * 100_000, "nested deeper than 1024 levels"),
    "huge-number": (
        b'{"nodes": [{"id": "r", "layer": "room", "label": "r", "position": ['
        + b"1" * 5000
        + b", 0, 0]}]}",
        "too large to be finite",
    ),
    "nan": (
        b'{"nodes": [{"id": "r", "layer": "room", "label": "r", "position": [NaN, 0, 0]}]}',
        "not valid JSON",
    ),
    "deep-node-link": (
        b'{"directed": true, "nodes": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
        "nested deeper",
    ),
}


def one_error_line(err: str, command: str) -> None:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"ceci {command}: error: "), err
    assert len(lines[0]) < 400  # names the problem, does not echo the file


@pytest.mark.parametrize("kind", sorted(BAD_FILES))
@pytest.mark.parametrize(
    "argv",
    [
        lambda f: model("affordance", f),
        lambda f: model("plan", f, "fetch a chair to drag", "--start", "r"),
        lambda f: ["import", "--from", "node-link", f, "--out", f + ".out.json"],
    ],
    ids=["affordance", "plan", "import-node-link"],
)
def test_bad_files_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str, argv: object
) -> None:
    content, says = BAD_FILES[kind]
    path = tmp_path / f"{kind}.json"
    path.write_bytes(content)
    args = argv(str(path))  # type: ignore[operator]
    code, _, err = run(capsys, *args)
    assert code == 2, err
    one_error_line(err, args[0])
    assert says in err


@pytest.mark.parametrize("kind", ["not-utf8", "deep", "huge-number"])
def test_bad_spark_dsg_files_are_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, kind: str
) -> None:
    pytest.importorskip("spark_dsg")
    path = tmp_path / f"{kind}.json"
    path.write_bytes(BAD_FILES[kind][0])
    code, _, err = run(
        capsys, "import", "--from", "spark-dsg", str(path), "--out", str(tmp_path / "o.json")
    )
    assert code == 2, err
    one_error_line(err, "import")


# ------------------------------------------------------------------ --out
def test_out_to_a_folder_fails_before_the_work(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    pytest.importorskip("spark_dsg")
    args = model("affordance", "--format", "spark-dsg", str(SPARK_EXAMPLE), "--out", str(tmp_path))
    code, out, err = run(capsys, *args)
    assert code == 1 and out == ""  # nothing computed, nothing printed as done
    one_error_line(err, "affordance")
    assert "it is a folder" in err


def test_out_that_the_library_does_not_write_is_a_failure(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Spark-DSG's save reports no error for a path it cannot write (here under /proc)."""
    pytest.importorskip("spark_dsg")
    if not Path("/proc/self").exists():
        pytest.skip("needs /proc")
    args = model(
        "affordance", "--format", "spark-dsg", str(SPARK_EXAMPLE), "--out", "/proc/ceci-test.json"
    )
    code, _, err = run(capsys, *args)
    assert code == 1
    one_error_line(err, "affordance")
    assert "cannot write '/proc/ceci-test.json': it was not written" in err
    assert "wrote" not in err


def test_out_in_missing_folders_is_written_and_checked(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    pytest.importorskip("spark_dsg")
    out = tmp_path / "new" / "deeper" / "annotated.json"
    code, _, err = run(
        capsys, *model("affordance", "--format", "spark-dsg", str(SPARK_EXAMPLE), "--out", str(out))
    )
    assert code == 0, err
    assert out.stat().st_size > 0 and f"wrote {out}" in err


@pytest.mark.parametrize("where", ["folder", "under-a-file"])
def test_import_out_that_cannot_be_written(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, where: str
) -> None:
    source = tmp_path / "g.node-link.json"
    graph = json.loads(EXAMPLE_GRAPH.read_text())
    source.write_text(
        json.dumps({"directed": True, "nodes": graph["nodes"], "edges": graph["edges"]})
    )
    blocker = tmp_path / "file"
    blocker.write_text("x")
    out = tmp_path if where == "folder" else blocker / "g.json"
    code, stdout, err = run(capsys, "import", "--from", "node-link", str(source), "--out", str(out))
    assert code == 1 and "wrote" not in stdout
    one_error_line(err, "import")


# ------------------------------------------------------------------ limits, terminal
def test_start_position_beyond_the_coordinate_limit(capsys: pytest.CaptureFixture[str]) -> None:
    """1e308 used to give a room order with a duplicate room and an expected cost of 1e308."""
    code, out, err = run(
        capsys,
        *model("plan", str(EXAMPLE_GRAPH), "fetch a chair to drag", "--start", "1e308,0,-1e308"),
    )
    assert code == 2 and out == ""
    one_error_line(err, "plan")
    assert "CECI_MAX_COORDINATE_M" in err


def test_import_applies_the_service_limits(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    graph = json.loads(EXAMPLE_GRAPH.read_text())
    graph["nodes"][1]["position"] = [1e300, 0.0, 0.0]
    source = tmp_path / "far.json"
    source.write_text(
        json.dumps({"directed": True, "nodes": graph["nodes"], "edges": graph["edges"]})
    )
    code, _, err = run(
        capsys, "import", "--from", "node-link", str(source), "--out", str(tmp_path / "o.json")
    )
    assert code == 2, err
    assert "CECI_MAX_COORDINATE_M" in err and "Traceback" not in err
    assert not (tmp_path / "o.json").exists()


def test_control_characters_from_arguments_and_files_are_escaped(
    capsys: pytest.CaptureFixture[str],
) -> None:
    evil = "chair\x1b[2J\x00\u202e"
    code, _, err = run(
        capsys,
        *model(
            "plan",
            str(EXAMPLE_GRAPH),
            "fetch a chair to drag",
            "--start",
            "corridor",
            "--excluded",
            evil,
        ),
    )
    assert code == 2
    assert "\x1b" not in err and "\x00" not in err and "\u202e" not in err
    assert "chair\\x1b[2J\\x00\\u202e" in err


def test_terminal_safe() -> None:
    assert (
        terminal_safe("a\x1b[31mb\x07\x9b\u200b\ufeff\nc\td")
        == "a\\x1b[31mb\\x07\\x9b\\u200b\\ufeff\nc\td"
    )
    assert terminal_safe("küche 厨房") == "küche 厨房"


def test_truncated_house_file_is_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    pytest.importorskip("spark_dsg")
    from tests.model.interop.test_mp3d import write_house

    house = write_house(tmp_path / "h.house", 0.05)
    house.write_text("\n".join(house.read_text().splitlines()[:-4]) + "\n")
    code, out, err = run(
        capsys, "import", "--from", "mp3d", str(house), "--out", str(tmp_path / "o.json")
    )
    assert code == 2 and "wrote" not in out
    one_error_line(err, "import")
    assert "truncated or damaged" in err and "objects (O lines)" in err
