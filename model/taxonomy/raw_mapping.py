"""Raw detector/annotator categories → the 45 classes (or drop), with sub-category ground truth."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from functools import lru_cache
from pathlib import Path

from model.taxonomy.taxonomy import Taxonomy, label_key, load_taxonomy

DEFAULT_RAW_MAPPING_PATH = Path(__file__).with_name("raw_mapping.tsv")
DROP = "drop"
_RESOLVE_CACHE_MAX = 65_536


class RawMappingError(ValueError):
    """The mapping file is malformed; the message names the line."""


class LabelSource(StrEnum):
    """How a label was resolved."""

    CLASS = "class"  # the label names a class or structural label directly
    RAW = "raw"  # found in the raw mapping
    DROPPED = "dropped"  # the raw mapping says it is not an object of interest
    UNKNOWN = "unknown"  # not found anywhere
    OPEN_VOCAB = "open_vocab"  # unknown, but a fallback (an embedding) found a near raw name


@dataclass(frozen=True, slots=True)
class Resolution:
    """Result of resolving a label. `cls` is None for dropped and unknown labels."""

    cls: str | None
    source: LabelSource
    # Ground-truth distribution over the class's category affordances, or None.
    affordance: tuple[float, ...] | None = None
    # OPEN_VOCAB (and a DROPPED found by the fallback): the raw name matched and how similar.
    match: str | None = None
    similarity: float | None = None


# Resolves a label the mapping does not know (`model.taxonomy.open_vocab`), or None.
Fallback = Callable[[str], Resolution | None]


@dataclass(frozen=True, slots=True)
class RawEntry:
    raw_name: str
    cls: str  # a class name or DROP
    affordances: tuple[str, ...]
    note: str
    line: int


class RawMapping:
    """Lookup table from raw names to classes and ground-truth affordance vectors."""

    def __init__(
        self, entries: list[RawEntry], taxonomy: Taxonomy, fallback: Fallback | None = None
    ):
        self.taxonomy = taxonomy
        self.fallback = fallback  # asked only for labels that resolve to nothing (UNKNOWN)
        self.entries: dict[str, RawEntry] = {}
        # label → resolution; the mapping never changes after construction
        self._resolved: dict[str, Resolution] = {}
        for e in entries:
            key = label_key(e.raw_name)
            if key in self.entries:
                prev = self.entries[key]
                if (prev.cls, set(prev.affordances)) != (e.cls, set(e.affordances)):
                    raise RawMappingError(
                        f"line {e.line}: {e.raw_name!r} conflicts with line {prev.line} "
                        f"({prev.raw_name!r}) after normalization"
                    )
                continue
            self.entries[key] = e

    def with_fallback(self, fallback: Fallback | None) -> RawMapping:
        """The same entries, with `fallback` asked for unknown labels (its own resolve cache)."""
        out = RawMapping([], self.taxonomy, fallback)
        out.entries = self.entries
        return out

    def __contains__(self, raw_name: str) -> bool:
        return label_key(raw_name) in self.entries

    def resolve(self, label: str) -> Resolution:
        """Resolve a node label or raw name: class names first, then the raw mapping."""
        hit = self._resolved.get(label)
        if hit is None:
            if len(self._resolved) >= _RESOLVE_CACHE_MAX:  # unique labels from clients: bounded
                self._resolved.clear()
            hit = self._resolved[label] = self._resolve(label)
        return hit

    def resolve_object(self, label: str, raw_label: str | None) -> tuple[str | None, LabelSource]:
        """The class of an object node: its label, else its raw label, and where it came from."""
        res = self.resolve(label)
        structural = self.taxonomy.structural_labels
        if res.cls in structural:
            res = Resolution(None, LabelSource.UNKNOWN, None)
        if res.cls is None and raw_label:
            raw_res = self.resolve(raw_label)
            if raw_res.cls is not None and raw_res.cls not in structural:
                return raw_res.cls, raw_res.source
        return res.cls, res.source

    def _resolve(self, label: str) -> Resolution:
        cls = self.taxonomy.class_for(label)
        entry = self.entries.get(label_key(label))
        if entry is not None and entry.cls != DROP:
            return Resolution(entry.cls, LabelSource.RAW, self.ground_truth(entry))
        if cls is not None:
            return Resolution(cls, LabelSource.CLASS, None)
        if entry is not None:
            return Resolution(None, LabelSource.DROPPED, None)
        if self.fallback is not None:
            found = self.fallback(label)
            if found is not None:
                return found
        return Resolution(None, LabelSource.UNKNOWN, None)

    def ground_truth(self, entry: RawEntry) -> tuple[float, ...] | None:
        """The normalized affordance vector of an entry, in the category's affordance order."""
        if not entry.affordances:
            return None
        cat = self.taxonomy.category_of(entry.cls)
        assert cat is not None  # checked on load
        k = len(entry.affordances)
        return tuple(1.0 / k if a in entry.affordances else 0.0 for a in cat.affordances)


def parse_raw_mapping(text: str, taxonomy: Taxonomy, source: str = "<memory>") -> RawMapping:
    """Parse and validate the TSV text; every problem is reported with its line."""
    entries: list[RawEntry] = []
    problems: list[str] = []
    header_seen = False
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cols = line.rstrip("\n").split("\t")
        if not header_seen:
            header_seen = True
            if [c.strip() for c in cols[:3]] != ["raw_name", "class", "affordances"]:
                problems.append(f"line {lineno}: header must start raw_name, class, affordances")
            continue
        cols += [""] * (4 - len(cols))
        raw, cls, affs, note = (c.strip() for c in cols[:4])
        if not raw:
            problems.append(f"line {lineno}: empty raw_name")
            continue
        if cls != DROP and cls not in taxonomy.classes:
            problems.append(f"line {lineno}: {raw!r} maps to unknown class {cls!r}")
            continue
        aff_names = tuple(a.strip() for a in affs.split(",") if a.strip())
        if aff_names:
            cat = taxonomy.category_of(cls) if cls != DROP else None
            if cat is None:
                problems.append(
                    f"line {lineno}: {raw!r} has affordances but class {cls!r} has no category"
                )
                continue
            bad = [a for a in aff_names if a not in cat.affordances]
            if bad:
                problems.append(
                    f"line {lineno}: {raw!r}: {bad} not in {cat.name} affordances "
                    f"{list(cat.affordances)}"
                )
                continue
        entries.append(RawEntry(raw, cls, aff_names, note, lineno))
    if problems:
        raise RawMappingError(f"{source}: " + "; ".join(problems))
    try:
        return RawMapping(entries, taxonomy)
    except RawMappingError as exc:
        raise RawMappingError(f"{source}: {exc}") from None


def load_raw_mapping(
    path: Path | str | None = None, taxonomy: Taxonomy | None = None
) -> RawMapping:
    """Read the raw mapping (default: the packaged one) against a taxonomy (default: packaged)."""
    p = Path(path) if path is not None else DEFAULT_RAW_MAPPING_PATH
    tax = taxonomy or load_taxonomy()
    return _load_cached(str(p.resolve()), tax)


@lru_cache(maxsize=8)
def _load_cached(path: str, taxonomy: Taxonomy) -> RawMapping:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise RawMappingError(f"{path}: {exc}") from exc
    return parse_raw_mapping(text, taxonomy, source=path)
