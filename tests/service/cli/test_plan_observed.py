"""`ceci plan` shows each room's observed candidates, passes `--observed-only` and `--objective`."""

from __future__ import annotations

import json

import pytest

from service.cli.main import main
from tests.service.support import CHECKPOINT, EXAMPLE_GRAPH


def _plan(capsys: pytest.CaptureFixture[str], *extra: str) -> str:
    code = main(
        [
            "plan",
            str(EXAMPLE_GRAPH),
            "chair:dragged",
            "--start",
            "corridor",
            "--model-path",
            str(CHECKPOINT),
            *extra,
        ]
    )
    out, _ = capsys.readouterr()
    assert code == 0
    return out


def test_room_order_table_shows_observed_candidates(capsys: pytest.CaptureFixture[str]) -> None:
    out = _plan(capsys)
    table = out.split("room order:\n")[1].split("\n\n")[0].splitlines()
    assert table[0].split()[-2:] == ["observed", "candidates"]
    counts = {row.split()[1]: int(row.split()[-1]) for row in table[1:]}
    assert counts["office"] == 2 and counts["meeting_room"] == 3
    assert "room probabilities:" in out


def test_observed_only_keeps_rooms_with_candidates(capsys: pytest.CaptureFixture[str]) -> None:
    out = _plan(capsys, "--observed-only")
    table = out.split("room order:\n")[1].split("\n\n")[0].splitlines()
    assert all(int(row.split()[-1]) > 0 for row in table[1:])


def test_objective_flag_reaches_the_plan(capsys: pytest.CaptureFixture[str]) -> None:
    found = json.loads(_plan(capsys, "--json"))
    plain = json.loads(_plan(capsys, "--json", "--objective", "expected"))
    assert (found["objective"], plain["objective"]) == ("if_found", "expected")
    assert "if found:" in _plan(capsys)
    with pytest.raises(SystemExit):
        _plan(capsys, "--objective", "fastest")
