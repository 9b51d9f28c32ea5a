"""The packaged taxonomy, label normalization, and taxonomy-file validation."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest

from model.taxonomy.raw_mapping import LabelSource, load_raw_mapping, parse_raw_mapping
from model.taxonomy.taxonomy import (
    DEFAULT_TAXONOMY_PATH,
    Taxonomy,
    TaxonomyError,
    label_key,
    load_taxonomy,
    normalize_label,
    parse_taxonomy,
)

EXPECTED_CATEGORIES = {
    "chair": ("dragged", "carried", "stepped"),
    "fabric": ("floor", "furniture", "wet_surface"),
    "container_solids": ("food", "garbage", "clothes"),
    "container_liquids": ("cold_liquids", "hot_liquids", "non_drinkable"),
}

# A small, valid taxonomy file; the malformed variants below each break one field of it.
MINI_TOML = """\
structural_labels = ["room", "building"]
classes = ["chair", "table", "fabric"]

[categories.chair]
classes = ["chair"]
affordances = ["dragged", "carried"]

[categories.chair.phrases]
dragged = ["drag"]
"""


def _packaged_document() -> dict[str, Any]:
    with open(DEFAULT_TAXONOMY_PATH, "rb") as f:
        return tomllib.load(f)


def test_classes_are_the_45_of_the_toml_in_order(taxonomy: Taxonomy) -> None:
    assert taxonomy.classes == tuple(_packaged_document()["classes"])
    assert len(taxonomy.classes) == 45
    assert len(set(taxonomy.classes)) == 45


def test_four_categories_with_their_affordances(taxonomy: Taxonomy) -> None:
    got = {name: cat.affordances for name, cat in taxonomy.categories.items()}
    assert got == EXPECTED_CATEGORIES
    for name, cat in taxonomy.categories.items():
        assert cat.classes == (name,)
        assert taxonomy.category_of(name) is cat
        assert set(cat.phrases) == set(cat.affordances)
    assert taxonomy.category_of("table") is None


def test_output_slices_cover_all_affordances(taxonomy: Taxonomy) -> None:
    assert taxonomy.num_outputs == 12
    slices = taxonomy.output_slices
    assert list(slices) == list(EXPECTED_CATEGORIES)
    assert [(s.start, s.stop) for s in slices.values()] == [(0, 3), (3, 6), (6, 9), (9, 12)]


def test_input_labels_are_classes_then_room_building_unknown(taxonomy: Taxonomy) -> None:
    labels = taxonomy.input_labels
    assert len(labels) == 48
    assert labels[:45] == taxonomy.classes
    assert labels[-3:] == ("room", "building", "unknown")
    assert taxonomy.label_index() == {label: i for i, label in enumerate(labels)}


@pytest.mark.parametrize(
    ("raw", "normalized", "key"),
    [
        ("Office-Chairs", "office chairs", "office chair"),
        ("OFFICE CHAIR", "office chair", "office chair"),
        ("  office   chair ", "office chair", "office chair"),
        ("office_chair", "office chair", "office chair"),
        ("office/chair", "office chair", "office chair"),
        ("Book-Shelves", "book shelves", "book shelf"),
        ("shelves", "shelves", "shelf"),
        ("boxes", "boxes", "box"),
        ("benches", "benches", "bench"),
        ("dishes", "dishes", "dish"),
        ("batteries", "batteries", "battery"),
        ("glass", "glass", "glass"),
        ("bus", "bus", "bus"),
        ("chairs of office", "chairs of office", "chairs of office"),
    ],
)
def test_normalization(raw: str, normalized: str, key: str) -> None:
    assert normalize_label(raw) == normalized
    assert label_key(raw) == key


@pytest.mark.parametrize("raw", ["Office-Chairs", "office_chairs", "OFFICE CHAIR", "office chairs"])
def test_variants_resolve_through_the_raw_mapping_to_chair(raw: str, taxonomy: Taxonomy) -> None:
    res = load_raw_mapping(taxonomy=taxonomy).resolve(raw)
    assert (res.cls, res.source) == ("chair", LabelSource.RAW)
    assert res.affordance == pytest.approx((1.0, 0.0, 0.0))


@pytest.mark.parametrize(
    ("label", "cls"),
    [
        ("Coffee-Tables", "coffee_table"),
        ("washing machines", "washing_machine"),
        ("Rooms", "room"),
        ("stairs", "stairs"),
        ("Clothes", "clothes"),
        ("unknown", None),
        ("spaceship", None),
    ],
)
def test_class_for_normalizes(taxonomy: Taxonomy, label: str, cls: str | None) -> None:
    assert taxonomy.class_for(label) == cls


def test_new_category_in_a_toml_file_needs_no_code_change(tmp_path: Path) -> None:
    text = DEFAULT_TAXONOMY_PATH.read_text(encoding="utf-8") + (
        "\n[categories.pillow]\n"
        'classes = ["pillow"]\n'
        'question = "What should it support?"\n'
        'affordances = ["head", "back"]\n'
        'nouns = ["pillow", "cushion"]\n'
        "\n[categories.pillow.phrases]\n"
        'head = ["sleep"]\n'
        'back = ["sit up", "lean back"]\n'
    )
    path = tmp_path / "taxonomy.toml"
    path.write_text(text, encoding="utf-8")
    tax = load_taxonomy(path)
    assert list(tax.categories)[-1] == "pillow"
    assert tax.categories["pillow"].affordances == ("head", "back")
    assert tax.category_of("pillow") is tax.categories["pillow"]
    assert tax.num_outputs == 14
    assert tax.output_slices["pillow"] == slice(12, 14)
    mapping = parse_raw_mapping(
        "raw_name\tclass\taffordances\tnote\nbed pillow\tpillow\thead\t\n"
        "sofa cushion\tpillow\tback\t\nthrow pillow\tpillow\t\t\n",
        tax,
    )
    assert mapping.resolve("Bed-Pillows").affordance == (1.0, 0.0)
    assert mapping.resolve("sofa cushions").affordance == (0.0, 1.0)
    assert mapping.resolve("throw pillow").affordance is None
    assert tax.sha256 != load_taxonomy().sha256


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('classes = ["chair", "table", "fabric"]', 'classes = "chair"', "classes"),
        ('classes = ["chair", "table", "fabric"]', 'classes = ["chair", ""]', "classes"),
        ('structural_labels = ["room", "building"]', "", "structural_labels"),
        ('classes = ["chair", "table", "fabric"]', 'classes = ["chair", "Chairs"]', "classes"),
        ('classes = ["chair", "table", "fabric"]', 'classes = ["chair", "unknown"]', "classes"),
        ('classes = ["chair"]\n', 'classes = ["sofa"]\n', "categories.chair.classes"),
        (
            'affordances = ["dragged", "carried"]',
            'affordances = ["dragged", "dragged"]',
            "categories.chair.affordances",
        ),
        (
            'affordances = ["dragged", "carried"]',
            'affordances = ["dragged"]',
            "categories.chair.affordances",
        ),
        ('dragged = ["drag"]', 'dragged = ["drag"]\nflying = ["fly"]', "categories.chair.phrases"),
        ('dragged = ["drag"]', 'dragged = "drag"', "categories.chair.phrases.dragged"),
        (
            "[categories.chair.phrases]",
            '[categories.seat]\nclasses = ["chair"]\naffordances = ["a", "b"]\n\n'
            "[categories.chair.phrases]",
            "categories.seat.classes",
        ),
        ("[categories.chair]", "[categories.chair", "taxonomy.toml"),
    ],
    ids=[
        "classes-not-list",
        "empty-class",
        "no-structural",
        "duplicate-class",
        "reserved-unknown",
        "category-class-unknown",
        "duplicate-affordance",
        "one-affordance",
        "unknown-phrase-key",
        "phrases-not-list",
        "class-in-two-categories",
        "toml-syntax",
    ],
)
def test_malformed_taxonomy_file_names_the_field(
    tmp_path: Path, old: str, new: str, field: str
) -> None:
    assert old in MINI_TOML
    path = tmp_path / "taxonomy.toml"
    path.write_text(MINI_TOML.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(TaxonomyError) as exc:
        load_taxonomy(path)
    assert field in str(exc.value)


def test_mini_taxonomy_is_valid(tmp_path: Path) -> None:
    path = tmp_path / "taxonomy.toml"
    path.write_text(MINI_TOML, encoding="utf-8")
    tax = load_taxonomy(path)
    assert tax.input_labels == ("chair", "table", "fabric", "room", "building", "unknown")
    assert tax.categories["chair"].phrases == {"dragged": ("drag",), "carried": ()}


def test_sha256_is_stable_across_loads_and_paths(tmp_path: Path, taxonomy: Taxonomy) -> None:
    copy_path = tmp_path / "copy.toml"
    copy_path.write_bytes(DEFAULT_TAXONOMY_PATH.read_bytes())
    assert load_taxonomy(copy_path).sha256 == taxonomy.sha256
    assert parse_taxonomy(_packaged_document()).sha256 == taxonomy.sha256
    assert len(taxonomy.sha256) == 64


def test_sha256_ignores_phrases_nouns_and_questions(taxonomy: Taxonomy) -> None:
    doc = copy.deepcopy(_packaged_document())
    chair = doc["categories"]["chair"]
    chair["phrases"]["dragged"] = ["haul it across the floor"]
    chair["nouns"] = ["seat"]
    chair["question"] = "How would you move it?"
    assert parse_taxonomy(doc).sha256 == taxonomy.sha256


@pytest.mark.parametrize(
    "edit",
    ["rename-affordance", "reorder-affordances", "add-class"],
)
def test_sha256_changes_with_affordances_or_labels(taxonomy: Taxonomy, edit: str) -> None:
    doc = copy.deepcopy(_packaged_document())
    chair = doc["categories"]["chair"]
    if edit == "rename-affordance":
        chair["affordances"] = ["dragged", "carried", "climbed"]
        chair["phrases"]["climbed"] = chair["phrases"].pop("stepped")
    elif edit == "reorder-affordances":
        chair["affordances"] = ["carried", "dragged", "stepped"]
    else:
        doc["classes"] = [*doc["classes"], "vase"]
    assert parse_taxonomy(doc).sha256 != taxonomy.sha256
