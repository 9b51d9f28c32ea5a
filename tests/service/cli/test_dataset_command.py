"""`ceci dataset build` and `ceci dataset info` on a tiny generated HM3D fixture."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.data.dataset_cache import load_dataset
from service.cli.main import main
from tests.model.data.test_dataset import TRAIN_SCENES, VAL_SCENES, write_fixture


def test_build_writes_cache_and_prints_counts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = write_fixture(tmp_path / "data")
    out = tmp_path / "cache" / "ds.npz"
    args = ["dataset", "build", "--data", str(root), "--out", str(out), "--augment", "2"]
    rc = main([*args, "--heavy-augment", "3"])
    printed = capsys.readouterr().out
    assert rc == 0
    ds = load_dataset(out)
    assert len(ds.test) == len(VAL_SCENES)
    assert len(ds.train) == (1 + 2 + 3) * (len(TRAIN_SCENES) - 1)
    assert "heavy copies 3" in printed
    for word in ("train", "val", "test", "gt:chair", "build:"):
        assert word in printed
    assert main(["dataset", "info", str(out)]) == 0
    assert "gt:container_liquids" in capsys.readouterr().out


def test_build_without_data_is_exit_2_naming_the_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["dataset", "build", "--data", str(tmp_path), "--out", str(tmp_path / "x.npz")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("ceci dataset build: error: HM3D data not found")
    assert "HM3DSem-v0.2.zip" in err and "--data" in err
    assert not (tmp_path / "x.npz").exists()


def test_the_old_flag_spellings_still_work_with_a_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = write_fixture(tmp_path / "data")
    out = tmp_path / "ds.npz"
    argv = ["dataset", "build", "--hm3d", str(root), "--out", str(out), "--seed", "3"]
    assert main([*argv, "--augment", "1"]) == 0
    err = capsys.readouterr().err
    assert "ceci dataset build: warning: --hm3d is now --data" in err
    assert "--seed is now --data-seed" in err
    assert load_dataset(out).summary.seed == 3


def test_info_on_a_broken_cache_is_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "bad.npz").write_bytes(b"nope")
    assert main(["dataset", "info", str(tmp_path / "bad.npz")]) == 2
    assert "not a readable dataset cache" in capsys.readouterr().err
