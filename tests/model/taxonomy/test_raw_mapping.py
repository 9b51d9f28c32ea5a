"""The packaged raw-category mapping: coverage of HM3D and Matterport3D, reviewed examples, loader errors."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import pytest

from model.data.hm3d import read_regions
from model.paths import data_dir, hm3d_zip
from model.taxonomy.raw_mapping import (
    DROP,
    LabelSource,
    RawMapping,
    RawMappingError,
    load_raw_mapping,
    parse_raw_mapping,
)
from model.taxonomy.taxonomy import Taxonomy, label_key

HEADER = "raw_name\tclass\taffordances\tnote\n"


def _data_file(path_of: Callable[[Path], Path]) -> Path:
    root = data_dir()
    if root is None:
        pytest.skip("no data directory (set CECI_DATA_DIR or provide ../shared/data)")
    path = path_of(root)
    if not path.is_file():
        pytest.skip(f"{path} not present")
    return path


def _assert_all_resolve(names: set[str], mapping: RawMapping) -> None:
    unresolved = sorted(n for n in names if mapping.resolve(n).source is LabelSource.UNKNOWN)
    assert unresolved == [], (
        f"{len(unresolved)} raw names not in raw_mapping.tsv: {unresolved[:20]}"
    )
    for n in names:
        # Each name is in the mapping itself, or names a class directly.
        assert n in mapping or mapping.taxonomy.class_for(n) is not None, n


def test_every_hm3d_raw_category_resolves(mapping: RawMapping) -> None:
    zip_path = _data_file(hm3d_zip)
    names = {inst.raw_name for r in read_regions(zip_path) for inst in r.instances}
    assert len(names) == 1542
    _assert_all_resolve(names, mapping)


def test_every_matterport3d_raw_category_resolves(mapping: RawMapping) -> None:
    tsv = _data_file(lambda root: root / "matterport3d" / "category_mapping.tsv")
    with open(tsv, newline="", encoding="utf-8") as f:
        names = {row["raw_category"] for row in csv.DictReader(f, delimiter="\t")}
    assert len(names) > 1600
    _assert_all_resolve(names, mapping)


@pytest.mark.parametrize(
    ("raw", "cls", "vector"),
    [
        # chair affordances: dragged, carried, stepped
        ("office chair", "chair", (1.0, 0.0, 0.0)),
        ("desk chair", "chair", (1.0, 0.0, 0.0)),
        ("armchair", "chair", (1.0, 0.0, 0.0)),
        ("dining chair", "chair", (0.0, 1.0, 0.0)),
        ("kitchen chair", "chair", (0.0, 1.0, 0.0)),
        ("folding chair", "chair", (0.0, 1.0, 0.0)),
        ("stool", "chair", (0.0, 0.5, 0.5)),
        ("step stool", "chair", (0.0, 0.5, 0.5)),
        ("bar stool", "chair", (0.0, 0.5, 0.5)),
        # fabric: floor, furniture, wet_surface
        ("towel", "fabric", (0.0, 0.0, 1.0)),
        ("rug", "fabric", (1.0, 0.0, 0.0)),
        ("doormat", "fabric", (1.0, 0.0, 0.0)),
        ("blanket", "fabric", (0.0, 1.0, 0.0)),
        ("bath mat", "fabric", (0.5, 0.0, 0.5)),
        ("cloth", "fabric", (0.0, 0.0, 1.0)),
        # container_solids: food, garbage, clothes
        ("trashcan", "container_solids", (0.0, 1.0, 0.0)),
        ("waste bin", "container_solids", (0.0, 1.0, 0.0)),
        ("laundry basket", "container_solids", (0.0, 0.0, 1.0)),
        ("hamper", "container_solids", (0.0, 0.0, 1.0)),
        ("fruit bowl", "container_solids", (1.0, 0.0, 0.0)),
        ("lunch box", "container_solids", (1.0, 0.0, 0.0)),
        # container_liquids: cold_liquids, hot_liquids, non_drinkable
        ("mug", "container_liquids", (0.0, 1.0, 0.0)),
        ("kettle", "container_liquids", (0.0, 1.0, 0.0)),
        ("water bottle", "container_liquids", (1.0, 0.0, 0.0)),
        ("jug", "container_liquids", (1.0, 0.0, 0.0)),
        ("soap bottle", "container_liquids", (0.0, 0.0, 1.0)),
        ("shampoo", "container_liquids", (0.0, 0.0, 1.0)),
        ("vase", "container_liquids", (0.0, 0.0, 1.0)),
    ],
)
def test_reviewed_sub_category_ground_truth(
    mapping: RawMapping, raw: str, cls: str, vector: tuple[float, ...]
) -> None:
    res = mapping.resolve(raw)
    assert (res.cls, res.source) == (cls, LabelSource.RAW)
    assert res.affordance == pytest.approx(vector)


@pytest.mark.parametrize(
    ("raw", "cls"),
    [
        ("chair", "chair"),
        ("container", "container_solids"),
        ("box", "container_solids"),
        ("bottle", "container_liquids"),
    ],
)
def test_names_without_a_sub_category_carry_no_ground_truth(
    mapping: RawMapping, raw: str, cls: str
) -> None:
    res = mapping.resolve(raw)
    assert res.cls == cls
    assert res.affordance is None


@pytest.mark.parametrize(
    ("raw", "cls"),
    [
        ("couch", "sofa"),
        ("ceiling lamp", "lamp"),
        ("wall lamp", "lamp"),
        ("painting", "picture"),
        ("photo", "picture"),
        ("poster", "picture"),
        ("kitchen cabinet", "cabinet"),
        ("television", "tv"),
        ("Office-Chairs", "chair"),
        ("basket", "container_solids"),
        ("cup", "container_liquids"),
    ],
)
def test_reviewed_class_examples(mapping: RawMapping, raw: str, cls: str) -> None:
    assert mapping.resolve(raw).cls == cls


@pytest.mark.parametrize(
    "raw",
    [
        "wall",
        "ceiling",
        "floor",
        "door frame",
        "window frame",
        "beam",
        "pipe",
        "vent",
        "outlet",
        "switch",
        "clutter",
        "unknown",
        "decoration",
    ],
)
def test_structure_and_misc_are_dropped(mapping: RawMapping, raw: str) -> None:
    res = mapping.resolve(raw)
    assert (res.cls, res.source) == (None, LabelSource.DROPPED)


def test_every_class_has_a_raw_name(mapping: RawMapping, taxonomy: Taxonomy) -> None:
    used = {e.cls for e in mapping.entries.values()}
    assert set(taxonomy.classes) - used == set()


def test_raw_names_that_are_class_names_map_to_that_class(
    mapping: RawMapping, taxonomy: Taxonomy
) -> None:
    for cls in taxonomy.classes:
        entry = mapping.entries.get(label_key(cls))
        if entry is not None:
            assert entry.cls == cls, f"line {entry.line}: {entry.raw_name!r} → {entry.cls}"


def test_every_entry_has_a_known_class_or_drop(mapping: RawMapping, taxonomy: Taxonomy) -> None:
    assert all(e.cls == DROP or e.cls in taxonomy.classes for e in mapping.entries.values())


# --- loader errors -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("name\tclass\taffordances\nchair\tchair\t\n", "line 1: header must start raw_name"),
        (
            HEADER + "# comment\nspaceship\tvehicle\t\t\n",
            "line 3: 'spaceship' maps to unknown class",
        ),
        (HEADER + "big table\ttable\tcarried\t\n", "line 2: 'big table' has affordances but class"),
        (HEADER + "ceiling\tdrop\tfloor\t\n", "line 2: 'ceiling' has affordances but class 'drop'"),
        (HEADER + "mug\tcontainer_liquids\thot_liquids,garbage\t\n", "line 2: 'mug': ['garbage']"),
        (HEADER + "\tchair\t\t\n", "line 2: empty raw_name"),
        (
            HEADER + "office chair\tchair\tdragged\t\nOffice-Chairs\tchair\tcarried\t\n",
            "test.tsv: line 3: 'Office-Chairs' conflicts with line 2 ('office chair')",
        ),
    ],
    ids=[
        "bad-header",
        "unknown-class",
        "no-category",
        "drop-affs",
        "not-in-category",
        "empty-name",
        "conflicting-duplicate",
    ],
)
def test_loader_errors_name_the_line_and_name(taxonomy: Taxonomy, text: str, expected: str) -> None:
    with pytest.raises(RawMappingError) as exc:
        parse_raw_mapping(text, taxonomy, source="test.tsv")
    assert expected in str(exc.value)


def test_loader_collects_every_problem_and_names_the_source(taxonomy: Taxonomy) -> None:
    text = HEADER + "a\tnope\t\t\nb\tchair\tflying\t\n"
    with pytest.raises(RawMappingError) as exc:
        parse_raw_mapping(text, taxonomy, source="test.tsv")
    assert str(exc.value).startswith("test.tsv: ")
    assert "line 2: 'a'" in str(exc.value)
    assert "line 3: 'b'" in str(exc.value)


def test_identical_duplicates_after_normalization_are_accepted(taxonomy: Taxonomy) -> None:
    text = HEADER + "stool\tchair\tcarried,stepped\t\nStools\tchair\tcarried,stepped\tdup\n"
    m = parse_raw_mapping(text, taxonomy)
    assert len(m.entries) == 1
    assert m.resolve("STOOL").affordance == pytest.approx((0.0, 0.5, 0.5))


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope.tsv"
    with pytest.raises(RawMappingError, match=r"nope\.tsv"):
        load_raw_mapping(missing)


def test_duplicates_with_affordances_in_another_order_are_the_same(taxonomy: Taxonomy) -> None:
    text = HEADER + "stool\tchair\tcarried,stepped\t\nStools\tchair\tstepped,carried\t\n"
    mapping = parse_raw_mapping(text, taxonomy, source="test.tsv")
    assert mapping.resolve("stools").affordance == (0.0, 0.5, 0.5)


def test_resolve_cache_returns_the_same_answers_and_stays_bounded(taxonomy: Taxonomy) -> None:
    import model.taxonomy.raw_mapping as rm

    mapping = parse_raw_mapping(HEADER + "office chair\tchair\tdragged\t\n", taxonomy)
    first = mapping.resolve("Office-Chairs")
    assert mapping.resolve("Office-Chairs") is first
    assert first.affordance == (1.0, 0.0, 0.0)
    for i in range(rm._RESOLVE_CACHE_MAX + 10):
        mapping.resolve(f"thing {i}")
    assert len(mapping._resolved) <= rm._RESOLVE_CACHE_MAX
    assert mapping.resolve("office chair").cls == "chair"
