"""The room-type taxonomy: what each source's room names resolve to, and file validation."""

from __future__ import annotations

import pytest

from model.interop.mp3d import load_region_labels
from model.taxonomy.room_types import RoomTypesError, load_room_types, parse_room_types

# HM3D-Semantics' weighted votes (Per_Scene_Region_Weighted_Votes.csv) and what they name.
HM3D_VOTES = {
    "Bedroom": "bedroom",
    "Bathroom": "bathroom",
    "Kitchen": "kitchen",
    "Living room": "living_room",
    "Hall/stairwell": "hallway",
    "Office": "office",
    "Laundry room": "laundry_room",
    "Dining room": "dining_room",
    "Rec room": "rec_room",
    "Garage": "garage",
    "Unknown room": None,
    "Tie: Bedroom & Office": None,
}


def test_every_hm3d_vote_names_its_type_and_ties_name_none() -> None:
    types = load_room_types()
    assert {vote: types.type_of(vote) for vote in HM3D_VOTES} == HM3D_VOTES
    assert len(types) == 10 and types.names[0] == "bedroom"


@pytest.mark.parametrize(
    ("label", "expected"),
    [
        ("room", None),
        ("ROOM", None),
        ("kitchen", "kitchen"),
        ("Kitchens", "kitchen"),
        ("living-room", "living_room"),
        ("corridor", "hallway"),
        ("toilet", "bathroom"),
        ("family room", "living_room"),
        ("closet", None),
    ],
)
def test_labels_resolve_by_label_key(label: str, expected: str | None) -> None:
    types = load_room_types()
    assert types.type_of(label) == expected
    assert types.index(label) == (types.names.index(expected) if expected else -1)


@pytest.mark.parametrize(
    ("label", "expected"),
    [
        ("Tie: Bedroom & Office", ("bedroom", "office")),
        ("Tie: Laundry room & Bedroom & Kitchen", ("laundry_room", "bedroom", "kitchen")),
        ("Tie: Living room & Hall/stairwell", ("living_room", "hallway")),
        ("kitchen / dining room", ("kitchen", "dining_room")),
        ("office or bedroom", ("office", "bedroom")),
        ("Kitchen and Dining Room", ("kitchen", "dining_room")),
        ("bath & toilet", ("bathroom",)),  # both name one type: a plain type
        ("Hall/stairwell", ("hallway",)),  # a synonym as a whole, not a composite
        ("kitchen & closet", ()),  # a part that names no type: no type at all
        ("Unknown room", ()),
        ("&", ()),
        (
            "Tie: Bedroom & Office & Kitchen & Garage & Bathroom",
            ("bedroom", "office", "kitchen", "garage"),
        ),
    ],
)
def test_composite_labels_name_each_of_their_types(label: str, expected: tuple[str, ...]) -> None:
    types = load_room_types()
    assert tuple(types.names[i] for i in types.indices(label)) == expected
    if len(expected) != 1:
        assert types.index(label) == -1  # `index` names single types only


def test_matterport_region_names_that_have_a_type() -> None:
    types = load_room_types()
    named = {name: types.type_of(name) for name in load_region_labels().values()}
    assert named["bathroom"] == "bathroom" and named["hallway"] == "hallway"
    assert named["tv room"] == "living_room" and named["utility room"] == "laundry_room"
    assert named["closet"] is None and named["no label"] is None


def test_the_hash_covers_names_and_order_not_synonyms() -> None:
    a = parse_room_types({"types": {"a": {"synonyms": ["x"]}, "b": {}}})
    b = parse_room_types({"types": {"a": {"synonyms": ["y", "z"]}, "b": {}}})
    c = parse_room_types({"types": {"b": {}, "a": {}}})
    assert a.sha256 == b.sha256 != c.sha256


@pytest.mark.parametrize(
    ("doc", "needle"),
    [
        ({}, "non-empty \\[types\\]"),
        ({"types": {"a": {"synonyms": "x"}}}, "types.a.synonyms: expected a list"),
        ({"types": {"a": {"synonyms": ["hall"]}, "b": {"synonyms": ["Halls"]}}}, "already names"),
        ({"types": {"a": {"synonyms": ["rooms"]}}}, "'room' is the label"),
    ],
)
def test_malformed_files_are_refused_naming_the_problem(doc: dict, needle: str) -> None:
    with pytest.raises(RoomTypesError, match=needle):
        parse_room_types(doc)


def test_a_missing_file_is_a_room_types_error(tmp_path: object) -> None:
    with pytest.raises(RoomTypesError):
        load_room_types(f"{tmp_path}/nope.toml")
