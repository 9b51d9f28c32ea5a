"""The class and affordance taxonomy, read from `model/data/taxonomy.toml`, and label normalization."""

from __future__ import annotations

import hashlib
import json
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

DEFAULT_TAXONOMY_PATH = Path(__file__).with_name("taxonomy.toml")
UNKNOWN_LABEL = "unknown"


class TaxonomyError(ValueError):
    """The taxonomy file is malformed; the message says where."""


@dataclass(frozen=True, slots=True, eq=False)
class Category:
    """An entry-level affordance category: its classes, affordances and task phrases."""

    name: str
    classes: tuple[str, ...]
    affordances: tuple[str, ...]
    question: str
    nouns: tuple[str, ...]
    phrases: dict[str, tuple[str, ...]]


@dataclass(frozen=True, slots=True, eq=False)
class Taxonomy:
    """Object classes, structural labels and affordance categories."""

    classes: tuple[str, ...]
    structural_labels: tuple[str, ...]
    categories: dict[str, Category]
    source: str

    @property
    def input_labels(self) -> tuple[str, ...]:
        return (*self.classes, *self.structural_labels, UNKNOWN_LABEL)

    def label_index(self) -> dict[str, int]:
        """Map input label → one-hot index."""
        return {label: i for i, label in enumerate(self.input_labels)}

    @property
    def output_slices(self) -> dict[str, slice]:
        """Each category's slice of the model's concatenated affordance outputs."""
        out: dict[str, slice] = {}
        start = 0
        for name, cat in self.categories.items():
            out[name] = slice(start, start + len(cat.affordances))
            start += len(cat.affordances)
        return out

    @property
    def num_outputs(self) -> int:
        """Total affordance outputs over all categories."""
        return sum(len(c.affordances) for c in self.categories.values())

    def category_of(self, cls: str) -> Category | None:
        """The affordance category a class belongs to, or None."""
        for cat in self.categories.values():
            if cls in cat.classes:
                return cat
        return None

    def class_for(self, label: str) -> str | None:
        """The class or structural label that a label names after normalization, or None."""
        return _class_keys(self).get(label_key(label))

    @property
    def sha256(self) -> str:
        """Hash of what a checkpoint depends on: labels, classes and affordances (not phrases)."""
        canon = {
            "input_labels": list(self.input_labels),
            "categories": {
                n: {"classes": list(c.classes), "affordances": list(c.affordances)}
                for n, c in sorted(self.categories.items())
            },
        }
        return hashlib.sha256(json.dumps(canon, sort_keys=True).encode()).hexdigest()


_SPLIT = re.compile(r"[\s_\-/]+")


def _singular(word: str) -> str:
    """Simple English singular: `chairs`→`chair`, `shelves`→`shelf`, `boxes`→`box`."""
    if len(word) <= 3 or word.endswith(("ss", "us", "is")):
        return word
    if word.endswith("ves") and len(word) > 4:
        return word[:-3] + "f"
    if word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith(("ches", "shes", "xes", "sses", "zes")):
        return word[:-2]
    if word.endswith("s"):
        return word[:-1]
    return word


def normalize_label(label: str) -> str:
    """Lowercase, split on spaces/hyphens/underscores/slashes, collapse: `Office-Chairs` → `office chairs`."""
    return " ".join(w for w in _SPLIT.split(label.strip().lower()) if w)


def label_key(label: str) -> str:
    """Normalized form with the last word singularized: the key used for every lookup."""
    words = normalize_label(label).split(" ")
    if words and words[-1]:
        words[-1] = _singular(words[-1])
    return " ".join(words)


@lru_cache(maxsize=8)
def _class_keys_cached(source: str, labels: tuple[str, ...]) -> dict[str, str]:
    return {label_key(c): c for c in labels}


def _class_keys(tax: Taxonomy) -> dict[str, str]:
    return _class_keys_cached(tax.source, (*tax.classes, *tax.structural_labels))


def _tuple_of_str(value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
        raise TaxonomyError(f"{where}: expected a list of non-empty strings")
    return tuple(value)


def parse_taxonomy(data: dict[str, Any], source: str = "<memory>") -> Taxonomy:
    """Validate a parsed taxonomy document."""
    classes = _tuple_of_str(data.get("classes"), "classes")
    structural = _tuple_of_str(data.get("structural_labels"), "structural_labels")
    seen: set[str] = set()
    for c in (*classes, *structural):
        key = label_key(c)
        if key in seen:
            raise TaxonomyError(f"classes: duplicate label {c!r} (after normalization)")
        seen.add(key)
    if UNKNOWN_LABEL in seen:
        raise TaxonomyError(f"classes: {UNKNOWN_LABEL!r} is reserved")
    raw_cats = data.get("categories", {})
    if not isinstance(raw_cats, dict):
        raise TaxonomyError("categories: expected a table")
    categories: dict[str, Category] = {}
    owner: dict[str, str] = {}
    for name, raw in raw_cats.items():
        where = f"categories.{name}"
        cat_classes = _tuple_of_str(raw.get("classes"), f"{where}.classes")
        for c in cat_classes:
            if c not in classes:
                raise TaxonomyError(f"{where}.classes: {c!r} is not one of the classes")
            if c in owner:
                raise TaxonomyError(f"{where}.classes: {c!r} already belongs to {owner[c]!r}")
            owner[c] = name
        affordances = _tuple_of_str(raw.get("affordances"), f"{where}.affordances")
        if len(set(affordances)) != len(affordances) or len(affordances) < 2:
            raise TaxonomyError(f"{where}.affordances: need at least 2 distinct names")
        raw_phrases = raw.get("phrases", {})
        phrases: dict[str, tuple[str, ...]] = {}
        for aff in affordances:
            phrases[aff] = _tuple_of_str(raw_phrases.get(aff, []), f"{where}.phrases.{aff}")
        extra = set(raw_phrases) - set(affordances)
        if extra:
            raise TaxonomyError(f"{where}.phrases: unknown affordance(s) {sorted(extra)}")
        categories[name] = Category(
            name=name,
            classes=cat_classes,
            affordances=affordances,
            question=str(raw.get("question", "")),
            nouns=_tuple_of_str(raw.get("nouns", [name]), f"{where}.nouns"),
            phrases=phrases,
        )
    return Taxonomy(classes, structural, categories, source)


def load_taxonomy(path: Path | str | None = None) -> Taxonomy:
    """Read and validate a taxonomy TOML file (default: the packaged one)."""
    p = Path(path) if path is not None else DEFAULT_TAXONOMY_PATH
    return _load_cached(str(p.resolve()))


@lru_cache(maxsize=8)
def _load_cached(path: str) -> Taxonomy:
    return parse_taxonomy(read_toml(path, TaxonomyError), source=path)


def read_toml(path: str, error: type[Exception]) -> dict[str, Any]:
    """The file's TOML table; raises `error` naming the file when it cannot be read or parsed."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise error(f"{path}: {exc}") from exc
