"""The unresolvable-object shift on the Matterport3D example house (skips without the data)."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.evaluation.robustness import SHIFT_GOAL, robustness_markdown, shift_goal
from model.nn.predictor import Predictor
from model.paths import V1_CHECKPOINT, data_dir, mp3d_example_house

pytest.importorskip("spark_dsg.mp3d", reason="spark_dsg (ceci-planner[hydra]) missing")


def _house() -> Path:
    root = data_dir()
    house = mp3d_example_house(root) if root is not None else None
    if house is None or not house.is_file():
        pytest.skip("Matterport3D example house not available (set CECI_DATA_DIR)")
    return house


def test_unresolvable_objects_move_v2_nowhere_and_v1_measurably() -> None:
    from model.evaluation.robustness import unresolvable_shift

    result = unresolvable_shift(
        {"ceci": Predictor.from_checkpoint(), "previous": Predictor.from_checkpoint(V1_CHECKPOINT)},
        _house(),
    )
    assert result["unresolvable_added"] > 50  # walls, vents, ... of the real house
    ceci, previous = result["estimators"]["ceci"], result["estimators"]["previous"]
    assert ceci["objects"] == previous["objects"] > 20 and ceci["rooms"] == 10
    assert ceci["success_max"] == ceci["rooms_max"] == 0.0  # dropped in serving as in training
    assert previous["success_mean"] > SHIFT_GOAL  # v1 read them as `unknown` inputs
    goal = shift_goal(result)
    assert goal["met"] and goal["ceci"] == 0.0
    table = robustness_markdown(result)
    assert table[0] == "## Robustness to unresolvable objects"
    assert sum(line.startswith("| CECI") or line.startswith("| previous") for line in table) == 2
