"""Objects labelled with a layer word (`room`, `Rooms`, `BUILDING`) stay objects: a warning,
classified by their raw_label, else unknown; never a room or building input."""

from __future__ import annotations

import pytest

from model.graph.scene_graph import Layer, SceneGraph
from model.taxonomy.raw_mapping import LabelSource, load_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy

TAX = load_taxonomy()
MAPPING = load_raw_mapping(taxonomy=TAX)


def house(label: str, raw_label: str | None = None) -> SceneGraph:
    obj = {"id": "o", "layer": "object", "label": label}
    if raw_label is not None:
        obj["raw_label"] = raw_label
    return SceneGraph.from_dict(
        {
            "nodes": [
                {"id": "b", "layer": "building", "label": "building"},
                {"id": "r", "layer": "room", "label": "Room"},
                obj,
            ],
            "edges": [{"source": "b", "target": "r"}, {"source": "r", "target": "o"}],
        }
    )


@pytest.mark.parametrize(
    ("label", "layer"), [("room", "room"), ("Rooms", "room"), ("BUILDING", "building")]
)
def test_a_reserved_label_on_an_object_is_warned_about(label: str, layer: str) -> None:
    graph = house(label)
    assert graph.node("o").layer is Layer.OBJECT
    (warning,) = graph.warnings
    assert f"object 'o' is labelled {label!r}" in warning and f"the {layer} layer" in warning


def test_rooms_and_buildings_with_their_own_labels_are_not_warned_about() -> None:
    assert house("chair").warnings == []


@pytest.mark.parametrize("label", ["room", "Rooms", "BUILDING"])
def test_a_reserved_label_never_classifies_an_object(label: str) -> None:
    assert MAPPING.resolve_object(label, None) == (None, LabelSource.UNKNOWN)
    cls, _ = MAPPING.resolve_object(label, "office chair")
    assert cls == "chair"  # the raw label decides
    assert MAPPING.resolve_object(label, "rooms") == (None, LabelSource.UNKNOWN)
    assert MAPPING.resolve("room").cls == "room"  # as a label of a room it still is one
