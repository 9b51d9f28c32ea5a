"""Simulated fetch missions: layouts, walking rule, strategies and the summary (tiny scenes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bench import fetch_missions as fm
from model.evaluation.object_baselines import ClassPrior
from model.evaluation.success_estimators import IndependenceRooms
from model.evaluation.truth import room_rows
from model.graph.scene_graph import Layer
from tests.model import tiny_scenes as fx

TAX = fx.taxonomy()
MAPPING = fx.raw_mapping(TAX)


class PriorModel:
    """The class prior with the independence product as its room estimate."""

    def __init__(self, prior: ClassPrior):
        self.prior = prior
        self.rooms = IndependenceRooms(prior)

    def success_graph(self, enc):
        return self.prior.success_graph(enc)

    def room_graph(self, enc):
        return self.rooms.room_graph(enc)


@pytest.mark.parametrize("rooms", [1, 2, 7, 16, 36])
def test_layouts_are_connected_seeded_grids(rooms: int) -> None:
    a, b = fm.synthetic_layout(rooms, seed=5), fm.synthetic_layout(rooms, seed=5)
    assert np.array_equal(a.positions, b.positions) and a.doors == b.doors
    d = a.distances()
    assert d.shape == (rooms, rooms) and np.isfinite(d).all()
    assert np.allclose(d, d.T) and (np.diag(d) == 0).all()
    assert len(a.doors) >= rooms - 1
    for i, j in a.doors:  # doors join grid neighbours: centres one cell apart (± jitter)
        gap = np.linalg.norm(a.positions[i] - a.positions[j])
        assert gap <= fm.ROOM_M + 2 * math.sqrt(2) * fm.JITTER_M
    assert (
        fm.synthetic_layout(rooms, seed=6).positions.tolist() != a.positions.tolist() or rooms == 1
    )


def line_observation(truth_rooms: list[int], start: int = 0) -> fm.Observed:
    """Four rooms on a line 0-10-20-30 m, a true target in `truth_rooms`."""
    pos = np.array([0.0, 10.0, 20.0, 30.0])
    truth = np.zeros((4, TAX.num_outputs))
    truth[truth_rooms, 0] = 1.0
    return fm.Observed(
        scene=0,
        fraction=0.2,
        start=start,
        graph=None,  # type: ignore[arg-type]
        rooms=["r0", "r1", "r2", "r3"],
        dist=np.abs(pos[:, None] - pos[None, :]),
        truth=truth,
        candidates=np.zeros((4, len(TAX.categories)), dtype=bool),
        success={},
    )


def test_walk_follows_the_order_then_the_nearest_rooms() -> None:
    obs = line_observation([3])
    assert fm.walk([3], obs, 0) == 30.0
    assert fm.walk([2, 3], obs, 0) == 30.0
    assert fm.walk([3, 1], obs, 0) == 30.0
    obs = line_observation([1])
    assert fm.walk([3], obs, 0) == 30.0 + 20.0  # to r3, then nearest-first: r2, r1
    assert fm.walk([], obs, 0) == 10.0
    assert fm.complete([2, 2, 0], obs.dist, 0) == [2, 1, 3]  # repeats and the start dropped
    assert fm.walk([1], line_observation([]), 0) == math.inf


def test_strategies_on_tiny_buildings() -> None:
    train, test = fx.graphs(20, 1, TAX, MAPPING), fx.graphs(5, 3, TAX, MAPPING)
    prior = ClassPrior.fit(train, TAX)
    model = PriorModel(prior)
    observations = [
        fm.observe(g, s, 0.2, k, TAX, model, prior, prior, last=model)
        for s, g in enumerate(test)
        for k in range(2)
    ]
    obs = observations[0]
    assert obs.rooms == [test[0].node_ids[r] for r in room_rows(test[0], TAX)]
    assert [n.id for n in obs.graph.nodes_in(Layer.ROOM)] == obs.rooms
    assert all(n.position is not None for n in obs.graph.nodes_in(Layer.ROOM))
    assert len(obs.graph.adjacent_edges()) >= len(obs.rooms) - 1
    missions = fm.run_missions(observations, TAX)
    assert set(missions.distance) == {
        f"{c}/{a}" for c, cat in TAX.categories.items() for a in cat.affordances
    }
    for key, per in missions.distance.items():
        n = len(missions.scene[key])
        left = missions.left_out[key]
        assert n + left["no_target"] + left["target_in_start_room"] == len(observations)
        for s in fm.STRATEGIES:
            assert len(per[s]) == n and all(math.isfinite(v) and v > 0 for v in per[s])
        for i in range(n):  # nothing walks less than the oracle
            assert all(per[s][i] >= per["oracle"][i] - 1e-9 for s in fm.STRATEGIES)
        assert per["last"] == per["ceci"]  # the same model as the last one plans the same
    summary = fm.summarize(missions, len(test))
    assert summary["ratio"]["vs_last"]["ceci"]["ratio"] == pytest.approx(1.0)
    assert summary["missions"] == sum(len(v) for v in missions.scene.values())
    near = summary["ratio"]["vs_nearest_first"]["nearest_first"]
    assert near == {"ratio": 1.0, "low": 1.0, "high": 1.0}
    oracle = summary["ratio"]["vs_nearest_first"]["oracle"]
    assert oracle["ratio"] <= 1.0 and oracle["low"] <= oracle["ratio"] <= oracle["high"]


def test_rows_judge_the_goals() -> None:
    def task(near: float, prev: float) -> dict:
        r = {"ratio": {"vs_nearest_first": {"ceci": {"ratio": near, "low": 0, "high": 0}}}}
        r["ratio"]["vs_previous"] = {"ceci": {"ratio": prev, "low": 0, "high": 0}}
        return {**r, "missions": 10}

    result = {
        "overall": {**task(0.79, 0.9), "missions": 40},
        "headline": ["chair/dragged", "fabric/wet_surface"],
        "tasks": {"chair/dragged": task(0.9, 0.95), "fabric/wet_surface": task(0.9, 1.01)},
        "left_out": {"chair/dragged": {}, "fabric/wet_surface": {}},
        "seconds": {},
    }
    rows = fm.rows(result)
    assert [r[3] for r in rows] == [True, True, False]


def test_run_skips_without_data(tmp_path) -> None:
    with pytest.raises(FileNotFoundError):
        fm.run(data=tmp_path)


def test_the_last_model_is_left_out_when_there_is_none() -> None:
    train, test = fx.graphs(10, 1, TAX, MAPPING), fx.graphs(3, 2, TAX, MAPPING)
    prior = ClassPrior.fit(train, TAX)
    model = PriorModel(prior)
    observations = [fm.observe(g, s, 0.2, 0, TAX, model, prior, prior) for s, g in enumerate(test)]
    missions = fm.run_missions(observations, TAX)
    assert any(per["ceci"] for per in missions.distance.values())
    assert not any(per["last"] for per in missions.distance.values())
    summary = fm.summarize(missions, len(test))
    assert "last" not in summary["mean_m"] and "vs_last" not in summary["ratio"]
    result = {"overall": summary, "headline": [], "tasks": {}}
    assert "last" not in fm.format_summary(result).splitlines()[0].split()
