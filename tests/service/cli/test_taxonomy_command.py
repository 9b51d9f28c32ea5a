"""`ceci taxonomy report` on a tiny hand-made HM3D zip, and without data."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.paths import hm3d_zip
from service.cli.main import main
from tests.model.data.hm3d_zip import write_hm3d_zip

REGIONS = [
    ("00001-AAA", 0, "office chair_1:stool_2:wall_3:towel_4", "Office"),
    ("00002-BBB", 0, "mug_1:bottle_2:mystery thing_3", "Kitchen"),
]


def test_report_prints_counts_for_a_data_dir(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    write_hm3d_zip(hm3d_zip(tmp_path), REGIONS)
    assert main(["taxonomy", "report", "--data", str(tmp_path), "--top", "0"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "regions 2, object instances 7" in lines
    assert any(line.split() == ["mapped", "to", "a", "class", "5", "71.4%"] for line in lines)
    assert any(line.split() == ["chair", "2", "2", "100.0%"] for line in lines)
    assert any(line.split() == ["stool", "1", "carried,stepped"] for line in lines)
    assert any(line.split() == ["mystery", "thing", "1"] for line in lines)


def test_missing_data_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["taxonomy", "report", "--data", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ceci taxonomy report: error: no HM3D data")
    assert "HM3DSem-v0.2.zip" in err


def test_malformed_mapping_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    write_hm3d_zip(hm3d_zip(tmp_path), REGIONS)
    bad = tmp_path / "mapping.tsv"
    bad.write_text("raw_name\tclass\taffordances\nchair\tspaceship\t\n", encoding="utf-8")
    assert main(["taxonomy", "report", "--data", str(tmp_path), "--mapping", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ceci taxonomy report: error: ") and "'spaceship'" in err


def test_help_has_an_example(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["taxonomy", "report", "--help"])
    assert "Example: ceci taxonomy report" in capsys.readouterr().out
