"""Ground truth from annotations, room truth from the full graph, and partial observation."""

from __future__ import annotations

from model.evaluation.truth import (
    full_graphs,
    object_truth,
    observed,
    room_rows,
    room_truth,
    rows_by_id,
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
