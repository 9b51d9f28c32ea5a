"""Fetch missions with named and inspected objects (tiny scenes): known objects are fixed, the
replanning walk ends in a room holding a target, and the rows judge the goals."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bench import fetch_inspection as fi
from model.evaluation.object_baselines import ClassPrior
from model.evaluation.revealed import reveal_rng, revealed_outcomes
from model.nn.config import ContextConfig
from model.nn.context import ContextNet
from model.nn.estimates import ModelInfo
from model.nn.predictor import Predictor
from tests.model import tiny_scenes as fx

TAX = fx.taxonomy()
MAPPING = fx.raw_mapping(TAX)


def _predictor(evidence: bool, seed: int) -> Predictor:
    torch.manual_seed(seed)
    net = ContextNet(ContextConfig(hidden=8, evidence=evidence))
    return Predictor(net, TAX, MAPPING, ModelInfo("t", str(seed), "0" * 64))


@pytest.fixture(scope="module")
def runs():  # type: ignore[no-untyped-def]
    train, test = fx.graphs(10, 1, TAX, MAPPING), fx.graphs(3, 4, TAX, MAPPING)
    predictors = {"ceci": _predictor(True, 0), "last": _predictor(False, 1)}
    prior = ClassPrior.fit(train, TAX)
    return test, predictors, fi.run_conditions(test, TAX, predictors, prior, (0.2,), 2)


def test_known_objects_are_their_outcome_and_make_their_room_certain(runs) -> None:  # type: ignore[no-untyped-def]
    test, predictors, _ = runs
    g = test[0]
    known, _ = revealed_outcomes(g, TAX, 1.0, reveal_rng(0, g.scene_id, 1.0, 0))
    success, rooms = fi.knowing_estimates(predictors["last"], g, known)
    assert np.array_equal(success[known.known], known.afforded[known.known].astype(float))
    inside = np.flatnonzero((g.room >= 0) & known.afforded.any(axis=1))
    for i in inside.tolist():
        assert (rooms[g.room[i]][known.afforded[i]] == 1.0).all()


def test_every_condition_runs_the_same_missions(runs) -> None:  # type: ignore[no-untyped-def]
    _, _, (missions, counts) = runs
    today, named, inspection = (missions[c] for c in fi.CONDITIONS)
    assert set(today.scene) == set(named.scene) and today.scene == named.scene
    for key, per in inspection.distance.items():
        n = len(inspection.scene[key])
        assert 0 < n <= len(today.scene[key])  # the first draw only
        assert all(len(v) == n for v in per.values())
        assert all(math.isfinite(v) and v > 0 for v in per["ceci"])
        # the same missions without inspection are among today's walks
        assert set(per["nearest_first"]) <= set(today.distance[key]["nearest_first"])
        assert set(per["ceci_without_inspection"]) <= set(today.distance[key]["ceci"])
    assert counts["plans"] >= sum(len(s) for s in inspection.scene.values())


def test_rows_judge_the_goals() -> None:
    def part(ratio: float, strategies: tuple[str, ...]) -> dict:
        cell = {"ratio": ratio, "low": ratio, "high": ratio}
        return {
            "missions": 5,
            "mean_m": {s: {} for s in strategies},
            "ratio": {"vs_nearest_first": dict.fromkeys(strategies, cell)},
        }

    def cond(ratio: float, strategies: tuple[str, ...]) -> dict:
        return {"overall": part(ratio, strategies), "chair_dragged": part(ratio, strategies)}

    result = {
        "conditions": {
            "today": cond(0.9, fi.STATIC),
            "named": cond(0.69, fi.STATIC),
            "inspection": cond(0.66, fi.INSPECTED),
        },
        "plans_in_inspection": 3,
    }
    rows = fi.rows(result)
    assert [r[3] for r in rows] == [True, True, False]
    assert "today ceci 0.900x" in rows[0][2]
