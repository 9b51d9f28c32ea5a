"""Success-probability arrays: truth from annotations, room truth from the full graph, the
independence product and partial observation."""

from __future__ import annotations

import numpy as np
import pytest

from model.training.estimators import (
    DistributionSuccess,
    WithoutRoomTypes,
    checkpoint_estimator,
    full_graphs,
    has_room_types,
    independence_rooms,
    object_truth,
    observed,
    room_rows,
    room_truth,
    rows_by_id,
    without_room_types,
)
from tests.model import tiny_scenes as fx

TAX = fx.taxonomy()
MAPPING = fx.raw_mapping(TAX)


def office_and_bathroom():
    return fx.encode(fx.scene(["office", "bathroom", "kitchen"], 4), TAX, MAPPING, "s")


def test_truth_is_the_binary_annotation() -> None:
    enc = fx.encode(fx.scene(["office"], 0), TAX, MAPPING, "s")
    enc.target[1, :3] = [0.0, 0.5, 0.5]  # type: ignore[index]  # a stool-like annotation
    y = object_truth(enc)
    assert y[1, :3].tolist() == [0.0, 1.0, 1.0]


def test_room_truth_marks_rooms_holding_a_suitable_object() -> None:
    enc = office_and_bathroom()
    truth = room_truth(enc)
    rooms = {enc.node_ids[r]: truth[r] for r in room_rows(enc, TAX)}
    chair, fabric = list(TAX.output_slices.values())[:2]
    dragged, wet = chair.start, fabric.start + 2
    assert rooms["r0"][dragged] == 1.0 and rooms["r0"][wet] == 0.0  # office chairs
    assert rooms["r1"][wet] == 1.0 and rooms["r1"][dragged] == 0.0  # bath towels
    assert rooms["r2"][chair.start + 1] == 1.0  # kitchen chairs are carried
    assert truth[0].sum() == 0  # the building row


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


def test_observed_copies_keep_every_room_and_are_seeded() -> None:
    enc = office_and_bathroom()
    part = observed(enc, TAX, 0.5, seed=3)
    assert part.num_nodes < enc.num_nodes
    assert [enc.node_ids[i] for i in room_rows(enc, TAX)] == [
        part.node_ids[i] for i in room_rows(part, TAX)
    ]
    again = observed(enc, TAX, 0.5, seed=3)
    assert again.node_ids == part.node_ids
    assert observed(enc, TAX, 0.0, seed=3) is enc
    back = rows_by_id(enc, part)
    assert [enc.node_ids[i] for i in back] == part.node_ids


def test_full_graphs_picks_the_complete_graph_of_each_scene() -> None:
    enc = office_and_bathroom()
    part = observed(enc, TAX, 0.5, seed=1)
    assert full_graphs([part, enc, observed(enc, TAX, 0.2, seed=2)]) == [enc]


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
