"""`ceci train`: deterministic checkpoints (same seed and data → same sha256), a generated model
card beside each, and no silent overwrite of tracked files."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from model.nn.checkpoint import file_sha256
from model.paths import DEFAULT_CHECKPOINT
from service.cli.common import is_tracked
from service.cli.main import main
from tests.model.training.tiny_cache import write_tiny_cache

TINY = ["--epochs", "3", "--hidden", "8", "--batch-size", "4", "--quiet"]


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_tiny_cache(tmp_path_factory.mktemp("train_cli") / "ds.npz", train=8)


def test_two_runs_with_the_same_seed_and_data_give_the_same_sha(
    cache: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first, second = tmp_path / "a" / "ceci.pt", tmp_path / "b" / "other.pt"
    for out in (first, second):  # dropout 0.3 (the default) makes the seeded RNG matter
        assert main(["train", "--dataset", str(cache), "--out", str(out), *TINY]) == 0
    printed = capsys.readouterr()
    assert file_sha256(first) == file_sha256(second)
    assert first.read_bytes() == second.read_bytes()
    cards = [json.loads(p.with_suffix(".json").read_text()) for p in (first, second)]
    assert [c["sha256"] for c in cards] == [file_sha256(first)] * 2
    assert cards[0]["file"] == "ceci.pt" and cards[1]["file"] == "other.pt"
    assert {k: v for k, v in cards[0].items() if k != "file"} == {
        k: v for k, v in cards[1].items() if k != "file"
    }
    assert cards[0]["training"]["epochs_run"] == 3 and "wall_s" not in cards[0]["training"]
    assert printed.err.count("ran all 3 epochs (best ") == 2  # --quiet: the summary line only
    assert f"wrote {first}" in printed.out and "model card" in printed.out


def test_another_seed_gives_another_sha(cache: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "s0.pt", tmp_path / "s1.pt"
    assert main(["train", "--dataset", str(cache), "--out", str(a), *TINY]) == 0
    assert main(["train", "--dataset", str(cache), "--out", str(b), "--seed", "1", *TINY]) == 0
    assert file_sha256(a) != file_sha256(b)


@pytest.mark.skipif(not is_tracked(DEFAULT_CHECKPOINT), reason="not a git checkout")
def test_the_shipped_model_is_not_overwritten(
    cache: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = file_sha256(DEFAULT_CHECKPOINT)
    card = DEFAULT_CHECKPOINT.with_suffix(".json").read_bytes()
    argv = ["train", "--dataset", str(cache), "--out", str(DEFAULT_CHECKPOINT), *TINY]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("ceci train: error: ") and "tracked by git" in err and "--force" in err
    assert file_sha256(DEFAULT_CHECKPOINT) == before
    assert DEFAULT_CHECKPOINT.with_suffix(".json").read_bytes() == card


@pytest.mark.skipif(shutil.which("git") is None, reason="git missing")
def test_force_overwrites_a_tracked_file(cache: Path, tmp_path: Path) -> None:
    repo = tmp_path / "repo"
    repo.mkdir()
    subprocess.run(["git", "init", "-q"], cwd=repo, check=True)
    out = repo / "weights" / "m.pt"
    out.parent.mkdir()
    out.write_bytes(b"old")
    subprocess.run(["git", "add", "weights/m.pt"], cwd=repo, check=True)
    assert is_tracked(out) and not is_tracked(repo / "weights" / "m.json")
    assert main(["train", "--dataset", str(cache), "--out", str(out), *TINY]) == 2
    assert out.read_bytes() == b"old"
    assert main(["train", "--dataset", str(cache), "--out", str(out), "--force", *TINY]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["sha256"] == file_sha256(out)


def test_the_defaults_train_the_shipped_configuration() -> None:
    """`ceci train` with no flags trains the shipped network (width, dropout, class-type term)
    with the shipped optimisation settings."""
    from model.nn.checkpoint import load_checkpoint
    from model.taxonomy.room_types import load_room_types
    from model.taxonomy.taxonomy import load_taxonomy
    from service.cli.main import build_parser
    from service.cli.train import _configs, _resolve_defaults

    tax = load_taxonomy()
    args = build_parser().parse_args(["train"])
    _resolve_defaults(args)
    config, train_config = _configs(args, tax, load_room_types())
    ckpt = load_checkpoint(DEFAULT_CHECKPOINT, tax)
    assert config == ckpt.config
    assert train_config == ckpt.train_config
