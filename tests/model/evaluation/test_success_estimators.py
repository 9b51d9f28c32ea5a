"""Success estimators: the independence product, the v1 definitions and withheld room types."""

from __future__ import annotations

import numpy as np
import pytest

from model.evaluation.success_estimators import (
    DistributionSuccess,
    WithoutRoomTypes,
    checkpoint_estimator,
    has_room_types,
    independence_rooms,
    without_room_types,
)
from model.evaluation.truth import room_rows
from tests.model import tiny_scenes as fx

TAX = fx.taxonomy()
MAPPING = fx.raw_mapping(TAX)


def office_and_bathroom():
    return fx.encode(fx.scene(["office", "bathroom", "kitchen"], 4), TAX, MAPPING, "s")


def test_independence_product_per_room() -> None:
    enc = office_and_bathroom()
    rng = np.random.default_rng(0)
    success = np.zeros((enc.num_nodes, TAX.num_outputs))
    cat = enc.category >= 0
    success[cat] = rng.random((int(cat.sum()), TAX.num_outputs))
    out = independence_rooms(enc, success)
    for r in room_rows(enc, TAX).tolist():
        members = np.flatnonzero((enc.room == r) & cat)
        expected = 1 - np.prod(1 - success[members], axis=0)
        assert out[r] == pytest.approx(expected)
    assert (out[enc.labels != TAX.label_index()["room"]] == 0).all()


def test_a_distribution_only_predictor_uses_the_v1_definitions() -> None:
    enc = office_and_bathroom()

    class V1:
        def forward_probs(self, g):
            out = np.zeros((g.num_nodes, TAX.num_outputs))
            out[g.category >= 0, :3] = [0.6, 0.3, 0.1]
            return out

    est = checkpoint_estimator(V1())
    assert isinstance(est, DistributionSuccess)
    assert np.array_equal(est.success_graph(enc), V1().forward_probs(enc))
    assert np.allclose(est.room_graph(enc), independence_rooms(enc, V1().forward_probs(enc)))


def test_room_types_are_withheld_only_where_present() -> None:
    import dataclasses

    enc = office_and_bathroom()
    assert not has_room_types([enc])
    assert without_room_types(enc) is enc
    if "room_label" in {f.name for f in dataclasses.fields(enc)}:  # encodings with room types
        typed = dataclasses.replace(enc, room_label=np.arange(enc.num_nodes))
        assert has_room_types([typed])
        assert (without_room_types(typed).room_label == -1).all()

    class Spy:
        def success_graph(self, g):
            self.seen = g
            return np.zeros((g.num_nodes, TAX.num_outputs))

        room_graph = success_graph

    spy = Spy()
    WithoutRoomTypes(spy).room_graph(enc)
    assert not has_room_types([spy.seen])
