"""HM3D coverage report: exact counts on a tiny hand-made statistics zip."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.data.mapping_coverage import ClassCount, TaxonomyReport, format_report, taxonomy_report
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy
from tests.model.data.hm3d_zip import write_hm3d_zip


def _class_count(report: TaxonomyReport, cls: str) -> ClassCount:
    return next(c for c in report.classes if c.cls == cls)


MAPPING_TSV = """raw_name\tclass\taffordances\tnote
office chair\tchair\tdragged\t
dining chair\tchair\tcarried\t
towel\tfabric\twet_surface\t
trashcan\tcontainer_solids\tgarbage\t
box\tcontainer_solids\t\t
mug\tcontainer_liquids\thot_liquids\t
bottle\tcontainer_liquids\t\t
wall\tdrop\t\t
floor\tdrop\t\t
"""

# (scene, region, instances, weighted room proposal)
REGIONS = [
    (
        "00001-AAA",
        0,
        "office chair_1:office chair_2:chair_3:wall_4:towel_5:mystery thing_6",
        "Office",
    ),
    ("00001-AAA", 1, "Office-Chairs_7:bottle_8:mug_9:sofa_10", "Living room"),
    ("00002-BBB", 0, "dining chair_1:trashcan_2:box_3:floor_4:mystery thing_5", "Kitchen"),
]


@pytest.fixture
def report(tmp_path: Path, mapping: RawMapping, taxonomy: Taxonomy) -> TaxonomyReport:
    return taxonomy_report(write_hm3d_zip(tmp_path / "hm3d.zip", REGIONS), mapping, taxonomy)


def test_totals_split_instances_into_mapped_dropped_unknown(report: TaxonomyReport) -> None:
    assert (report.regions, report.instances) == (3, 15)
    assert (report.mapped, report.dropped, report.unknown) == (11, 2, 2)
    assert report.unknown_names == (("mystery thing", 2),)


def test_class_counts_merge_spellings_into_one_sub_category(report: TaxonomyReport) -> None:
    chair = _class_count(report, "chair")
    assert (chair.category, chair.instances, chair.labelled) == ("chair", 5, 4)
    subs = [(s.raw_name, s.instances, s.affordance) for s in chair.sub_categories]
    # `Office-Chairs` joins `office chair` (the more frequent spelling names it).
    assert subs == [
        ("office chair", 3, (1.0, 0.0, 0.0)),
        ("chair", 1, None),
        ("dining chair", 1, (0.0, 1.0, 0.0)),
    ]


@pytest.mark.parametrize(
    ("cls", "instances", "labelled"),
    [("fabric", 1, 1), ("container_solids", 2, 1), ("container_liquids", 2, 1), ("sofa", 1, 0)],
)
def test_class_counts(report: TaxonomyReport, cls: str, instances: int, labelled: int) -> None:
    c = _class_count(report, cls)
    assert (c.instances, c.labelled) == (instances, labelled)


def test_every_taxonomy_class_is_listed(report: TaxonomyReport, taxonomy: Taxonomy) -> None:
    assert tuple(c.cls for c in report.classes) == taxonomy.classes
    assert _class_count(report, "bed").instances == 0
    assert sum(c.instances for c in report.classes) == report.mapped


@pytest.mark.parametrize(
    ("category", "instances", "labelled", "fraction"),
    [
        ("chair", 5, 4, 0.8),
        ("fabric", 1, 1, 1.0),
        ("container_solids", 2, 1, 0.5),
        ("container_liquids", 2, 1, 0.5),
    ],
)
def test_category_coverage(
    report: TaxonomyReport, category: str, instances: int, labelled: int, fraction: float
) -> None:
    cov = report.category(category)
    assert (cov.instances, cov.labelled) == (instances, labelled)
    assert cov.fraction == pytest.approx(fraction)


def test_format_report_shows_totals_categories_and_sub_categories(report: TaxonomyReport) -> None:
    text = format_report(report, top=2)
    lines = text.splitlines()
    assert "regions 3, object instances 15" in lines
    assert any(line.split() == ["mapped", "to", "a", "class", "11", "73.3%"] for line in lines)
    assert any(line.split() == ["chair", "5", "4", "80.0%"] for line in lines)
    assert "Sub-categories of chair (2 of 3)" in lines
    assert any(line.split() == ["office", "chair", "3", "dragged"] for line in lines)
    assert any(line.split() == ["mystery", "thing", "2"] for line in lines)
    # top=2 hides the third chair sub-category; top=None lists it.
    assert not any(line.split()[:2] == ["dining", "chair"] for line in lines)
    assert any(
        line.split() == ["dining", "chair", "1", "carried"]
        for line in format_report(report, top=None).splitlines()
    )
