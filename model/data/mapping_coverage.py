"""How the raw mapping covers HM3D: instances per class and sub-category, and ground-truth coverage."""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

from model.data.hm3d import read_regions
from model.taxonomy.raw_mapping import LabelSource, RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, label_key, load_taxonomy


@dataclass(frozen=True, slots=True)
class SubCategoryCount:
    """One raw name (after `label_key`) within a class."""

    raw_name: str  # the most frequent spelling in the data
    instances: int
    affordance: tuple[float, ...] | None  # ground-truth distribution, None when unlabelled

    @property
    def labelled(self) -> bool:
        return self.affordance is not None


@dataclass(frozen=True, slots=True)
class ClassCount:
    """Instances of one class, split by sub-category (most frequent first)."""

    cls: str
    category: str | None  # the class's affordance category, or None
    instances: int
    labelled: int  # instances whose sub-category carries ground truth
    sub_categories: tuple[SubCategoryCount, ...]


@dataclass(frozen=True, slots=True)
class CategoryCoverage:
    """Ground-truth coverage of one affordance category."""

    category: str
    affordances: tuple[str, ...]
    instances: int
    labelled: int

    @property
    def fraction(self) -> float:
        """Share of the category's instances with ground truth (0 when it has none)."""
        return self.labelled / self.instances if self.instances else 0.0


@dataclass(frozen=True, slots=True)
class TaxonomyReport:
    """Counts over every object instance of every region in an HM3D statistics zip."""

    source: str
    regions: int
    instances: int
    mapped: int
    dropped: int
    unknown: int
    classes: tuple[ClassCount, ...]  # in taxonomy order, including classes with no instances
    categories: tuple[CategoryCoverage, ...]  # in taxonomy order
    unknown_names: tuple[tuple[str, int], ...]  # unresolved raw names, most frequent first

    def category(self, name: str) -> CategoryCoverage:
        """The coverage of one category; KeyError naming it if it is not in the taxonomy."""
        for c in self.categories:
            if c.category == name:
                return c
        raise KeyError(f"{name!r} is not a category of this report")


def taxonomy_report(
    zip_path: str | Path,
    mapping: RawMapping | None = None,
    taxonomy: Taxonomy | None = None,
) -> TaxonomyReport:
    """Resolve every HM3D instance in `zip_path` through the mapping and count the results."""
    tax = taxonomy or (mapping.taxonomy if mapping is not None else load_taxonomy())
    raw_map = mapping or load_raw_mapping(taxonomy=tax)
    regions = read_regions(zip_path)

    names: Counter[str] = Counter(inst.raw_name for r in regions for inst in r.instances)
    mapped = dropped = unknown = 0
    per_class: dict[str, Counter[str]] = defaultdict(Counter)  # class → key → instances
    spelling: dict[str, Counter[str]] = defaultdict(Counter)  # key → spelling → instances
    truth: dict[str, tuple[float, ...] | None] = {}  # key → ground truth
    unknown_names: Counter[str] = Counter()
    for raw, n in names.items():
        res = raw_map.resolve(raw)
        if res.source is LabelSource.UNKNOWN:
            unknown += n
            unknown_names[raw] += n
        elif res.cls is None or res.cls not in tax.classes:
            dropped += n
        else:
            mapped += n
            key = label_key(raw)
            per_class[res.cls][key] += n
            spelling[key][raw] += n
            truth[key] = res.affordance

    classes: list[ClassCount] = []
    for cls in tax.classes:
        cat = tax.category_of(cls)
        subs = tuple(
            SubCategoryCount(spelling[key].most_common(1)[0][0], n, truth[key])
            for key, n in sorted(per_class[cls].items(), key=lambda kv: (-kv[1], kv[0]))
        )
        classes.append(
            ClassCount(
                cls=cls,
                category=cat.name if cat is not None else None,
                instances=sum(s.instances for s in subs),
                labelled=sum(s.instances for s in subs if s.labelled),
                sub_categories=subs,
            )
        )
    categories = tuple(
        CategoryCoverage(
            category=cat.name,
            affordances=cat.affordances,
            instances=sum(c.instances for c in classes if c.category == cat.name),
            labelled=sum(c.labelled for c in classes if c.category == cat.name),
        )
        for cat in tax.categories.values()
    )
    return TaxonomyReport(
        source=str(zip_path),
        regions=len(regions),
        instances=sum(names.values()),
        mapped=mapped,
        dropped=dropped,
        unknown=unknown,
        classes=tuple(classes),
        categories=categories,
        unknown_names=tuple(sorted(unknown_names.items(), key=lambda kv: (-kv[1], kv[0]))),
    )


def _pct(part: int, whole: int) -> str:
    return f"{100.0 * part / whole:5.1f}%" if whole else "    -"


def _vector(sub: SubCategoryCount, affordances: tuple[str, ...]) -> str:
    if sub.affordance is None:
        return "-"
    return ",".join(a for a, p in zip(affordances, sub.affordance, strict=True) if p > 0)


def format_report(report: TaxonomyReport, top: int | None = 10) -> str:
    """A plain-text table; `top` limits the sub-categories listed per category class (None: all)."""
    total = report.instances
    lines = [
        f"HM3D taxonomy report: {report.source}",
        f"regions {report.regions}, object instances {total}",
        f"  mapped to a class  {report.mapped:>8}  {_pct(report.mapped, total)}",
        f"  dropped            {report.dropped:>8}  {_pct(report.dropped, total)}",
        f"  unknown            {report.unknown:>8}  {_pct(report.unknown, total)}",
        "",
        "Ground truth per category",
        f"  {'category':<20} {'instances':>9} {'labelled':>9} {'share':>6}",
    ]
    for cov in report.categories:
        lines.append(
            f"  {cov.category:<20} {cov.instances:>9} {cov.labelled:>9} "
            f"{_pct(cov.labelled, cov.instances)}"
        )
    lines += [
        "",
        "Instances per class",
        f"  {'class':<20} {'instances':>9} {'labelled':>9} {'names':>6}",
    ]
    for c in report.classes:
        labelled = str(c.labelled) if c.category is not None else "-"
        lines.append(f"  {c.cls:<20} {c.instances:>9} {labelled:>9} {len(c.sub_categories):>6}")
    affs = {cov.category: cov.affordances for cov in report.categories}
    for c in report.classes:
        if c.category is None:
            continue
        shown = c.sub_categories if top is None else c.sub_categories[:top]
        lines += [
            "",
            f"Sub-categories of {c.cls} ({len(shown)} of {len(c.sub_categories)})",
            f"  {'raw name':<28} {'instances':>9}  ground truth",
        ]
        for s in shown:
            lines.append(f"  {s.raw_name:<28} {s.instances:>9}  {_vector(s, affs[c.category])}")
    if report.unknown_names:
        shown_unknown = report.unknown_names if top is None else report.unknown_names[:top]
        lines += ["", f"Unknown raw names ({len(shown_unknown)} of {len(report.unknown_names)})"]
        lines += [f"  {name:<28} {n:>9}" for name, n in shown_unknown]
    return "\n".join(lines) + "\n"
