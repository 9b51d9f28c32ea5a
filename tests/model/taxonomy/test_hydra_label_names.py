"""Every name of Hydra's `ade20k_mp3d` and `mpcat40` label spaces maps to a class or is
deliberately dropped by the packaged raw mapping (none is left `unknown`)."""

from __future__ import annotations

import pytest

from model.taxonomy.raw_mapping import LabelSource, RawMapping

# The names of Hydra's config/label_spaces/ade20k_mp3d_label_space.yaml, by label id 0..38.
ADE20K_MP3D = [
    "void",
    "wall",
    "floor",
    "chair",
    "door",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "window",
    "sofa",
    "bed",
    "curtain",
    "chest_of_drawers",
    "plant",
    "sink",
    "stairs",
    "ceiling",
    "toilet",
    "stool",
    "towel",
    "mirror",
    "tv_monitor",
    "shower",
    "column",
    "bathtub",
    "counter",
    "fireplace",
    "lighting",
    "railing",
    "shelving",
    "blinds",
    "seating",
    "board_panel",
    "furniture",
    "appliances",
    "clothes",
    "objects",
    "misc",
]
# The names of Hydra's config/label_spaces/mpcat40_label_space.yaml, by label id 0..41.
MPCAT40 = [
    "void",
    "wall",
    "floor",
    "chair",
    "door",
    "table",
    "picture",
    "cabinet",
    "cushion",
    "window",
    "sofa",
    "bed",
    "curtain",
    "chest_of_drawers",
    "plant",
    "sink",
    "stairs",
    "ceiling",
    "toilet",
    "stool",
    "towel",
    "mirror",
    "tv_monitor",
    "shower",
    "column",
    "bathtub",
    "counter",
    "fireplace",
    "lighting",
    "beam",
    "railing",
    "shelving",
    "blinds",
    "gym_equipment",
    "seating",
    "board_panel",
    "furniture",
    "appliances",
    "clothes",
    "objects",
    "misc",
    "unknown",
]
# The reviewed judgements for the names that needed a row of their own.
EXPECTED = {
    "tv_monitor": "tv",
    "lighting": "lamp",
    "seating": "bench",
    "chest_of_drawers": "dresser",
    "stool": "chair",
    "towel": "fabric",
    "board_panel": None,  # dropped
    "void": None,
    "appliances": None,
}


def test_the_lists_are_the_label_spaces_sizes() -> None:
    assert len(ADE20K_MP3D) == 39 and len(set(ADE20K_MP3D)) == 39
    assert len(MPCAT40) == 42 and len(set(MPCAT40)) == 42


@pytest.mark.parametrize("name", sorted(set(ADE20K_MP3D) | set(MPCAT40)))
def test_each_hydra_name_maps_to_a_class_or_is_dropped(mapping: RawMapping, name: str) -> None:
    resolved = mapping.resolve(name)
    assert resolved.source in (LabelSource.RAW, LabelSource.CLASS, LabelSource.DROPPED), name
    assert (resolved.cls is None) == (resolved.source is LabelSource.DROPPED), name
    if name in EXPECTED:
        assert resolved.cls == EXPECTED[name]
