"""Every file the CLI writes is atomic and honest: SIGKILL at any moment of `ceci import` leaves
the previous output byte for byte or the new one whole, and a full disk (RLIMIT_FSIZE) is a
non-zero exit naming the output, with no partial file and no "wrote"."""

from __future__ import annotations

import importlib.util
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bench.common import building_json
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH, REPO_ROOT

SPARK_EXAMPLE = REPO_ROOT / "service" / "api" / "examples" / "hydra_office_floor.json"
FULL_DISK_BYTES = 4096  # the largest file a command may write in the full-disk tests


def ceci(*args: str) -> list[str]:
    return [sys.executable, "-m", "service.cli.main", *args]


@pytest.fixture(scope="module")
def big_node_link(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A node-link graph whose import writes a few MB."""
    graph = building_json(12_000)
    path = tmp_path_factory.mktemp("big") / "big.node-link.json"
    path.write_text(json.dumps({"directed": True, **graph}), encoding="utf-8")
    return path


def _old_output(folder: Path) -> tuple[Path, bytes]:
    out = folder / "graph.json"
    old = json.dumps(json.loads(EXAMPLE_GRAPH.read_text()), indent=2).encode()
    out.write_bytes(old)
    return out, old


def _files(folder: Path) -> dict[str, tuple[int, int]]:
    return {p.name: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.iterdir()}


@pytest.mark.parametrize("after_change_s", [0.0, 0.005, 0.02, 0.05, 0.2])
def test_sigkill_during_import_leaves_the_old_file_or_the_whole_new_one(
    big_node_link: Path, tmp_path: Path, after_change_s: float
) -> None:
    out, old = _old_output(tmp_path)
    before = _files(tmp_path)
    proc = subprocess.Popen(
        ceci("import", "--from", "node-link", str(big_node_link), "--out", str(out)),
        cwd=REPO_ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        while proc.poll() is None and _files(tmp_path) == before:
            time.sleep(0.0005)  # until the command starts writing
        time.sleep(after_change_s)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    now = out.read_bytes()
    if now != old:  # then it must be the whole new graph
        assert len(json.loads(now)["nodes"]) == len(json.loads(big_node_link.read_text())["nodes"])


def _full_disk(
    cmd: list[str], cwd: Path, max_bytes: int = FULL_DISK_BYTES
) -> subprocess.CompletedProcess[str]:
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (max_bytes, max_bytes))

    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1", "MPLCONFIGDIR": str(cwd / "mpl")}
    return subprocess.run(
        cmd,
        cwd=REPO_ROOT,
        env=env,
        preexec_fn=limit,
        capture_output=True,
        text=True,
        timeout=300,
    )


def _assert_refused(proc: subprocess.CompletedProcess[str], out: Path, old: bytes | None) -> None:
    assert proc.returncode == 1, proc.stderr
    assert "wrote" not in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    assert str(out) in proc.stderr and "cannot write" in proc.stderr, proc.stderr
    if old is None:
        assert not out.exists()
    else:
        assert out.read_bytes() == old
    leftovers = [p.name for p in out.parent.iterdir() if p.name.startswith(f".{out.stem}.")]
    assert leftovers == []


def test_a_full_disk_fails_import_naming_the_output(big_node_link: Path, tmp_path: Path) -> None:
    out, old = _old_output(tmp_path)
    proc = _full_disk(
        ceci("import", "--from", "node-link", str(big_node_link), "--out", str(out)), tmp_path
    )
    _assert_refused(proc, out, old)
    assert str(big_node_link) not in proc.stderr  # the input is not to blame


def test_a_full_disk_fails_plan_png(tmp_path: Path) -> None:
    png = tmp_path / "plan.png"
    cmd = ceci(
        "plan", str(EXAMPLE_GRAPH), "fetch a chair to drag", "--start", "corridor",
        "--png", str(png), "--model-path", str(CHECKPOINT),
    )  # fmt: skip
    _assert_refused(_full_disk(cmd, tmp_path), png, None)


@pytest.mark.skipif(importlib.util.find_spec("spark_dsg") is None, reason="spark_dsg missing")
def test_a_full_disk_fails_the_annotated_spark_dsg_copy(tmp_path: Path) -> None:
    """The library writes a short file without an error: the copy is read back before the
    rename, so the command cannot say "wrote" for it."""
    out = tmp_path / "annotated.json"
    cmd = ceci(
        "affordance", "--format", "spark-dsg", str(SPARK_EXAMPLE), "--out", str(out),
        "--model-path", str(CHECKPOINT),
    )  # fmt: skip
    # Reading the input writes it to a temporary file (its compact JSON, smaller than the
    # annotated copy): the limit lies between the two.
    doc = json.loads(SPARK_EXAMPLE.read_text())
    input_copy = len(json.dumps(doc).encode())
    _assert_refused(_full_disk(cmd, tmp_path, input_copy + 64), out, None)
