"""Room-level baselines: base rates, room-type rates and the room-context regression."""

from __future__ import annotations

import numpy as np
import pytest

from model.evaluation.proper_scores import observations, room_records
from model.evaluation.room_baselines import (
    BaseRate,
    ObservedBaseRate,
    RoomContextRooms,
    RoomTypeRate,
)
from model.evaluation.scores import scores
from model.evaluation.truth import room_rows, room_truth
from tests.model import tiny_scenes as fx

TAX = fx.taxonomy()
MAPPING = fx.raw_mapping(TAX)


def test_base_rate_is_the_share_of_training_rooms() -> None:
    train = fx.graphs(10, 1, TAX, MAPPING)
    base = BaseRate.fit(train, TAX)
    truth = np.vstack([room_truth(g)[room_rows(g, TAX)] for g in train])
    assert base.rate == pytest.approx(truth.mean(axis=0))
    g = train[0]
    out = base.room_graph(g)
    assert out[room_rows(g, TAX)] == pytest.approx(np.tile(base.rate, (len(room_rows(g, TAX)), 1)))


def _mean_brier(est, tests) -> float:
    recs = room_records(est, observations(tests, TAX, 0.2, seed=0), TAX)
    return float(np.mean([scores(r.p, r.y).brier for r in recs.values() if len(r.p)]))


def test_context_and_room_types_beat_the_constant_on_themed_rooms() -> None:
    train, test = fx.graphs(30, 1, TAX, MAPPING), fx.graphs(10, 3, TAX, MAPPING)
    base = _mean_brier(BaseRate.fit(train, TAX), test)
    assert _mean_brier(RoomContextRooms.fit(train, TAX), test) < 0.5 * base
    assert _mean_brier(RoomTypeRate.fit(train, TAX), test) < 0.5 * base
    assert _mean_brier(ObservedBaseRate.fit(train, TAX), test) < base


def test_room_type_rate_falls_back_to_the_base_rate() -> None:
    train = fx.graphs(10, 1, TAX, MAPPING)
    rates = RoomTypeRate.fit(train, TAX)
    g = fx.graphs(1, 5, TAX, MAPPING)[0]
    assert g.room_type is not None
    g.room_type = ["" for _ in g.room_type]
    out = rates.room_graph(g)[room_rows(g, TAX)]
    assert out == pytest.approx(np.tile(rates.base.rate, (out.shape[0], 1)))
