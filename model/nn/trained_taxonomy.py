"""The taxonomy and room types a checkpoint was trained with: their record in the checkpoint,
and how a taxonomy file read today compares with them."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from model.taxonomy.raw_mapping import DROP, RawEntry, RawMapping
from model.taxonomy.room_types import RoomTypes, parse_room_types
from model.taxonomy.taxonomy import Taxonomy, parse_taxonomy


def taxonomy_record(taxonomy: Taxonomy) -> dict[str, Any]:
    """What a checkpoint stores of its taxonomy (plain lists and dicts)."""
    return {
        "classes": list(taxonomy.classes),
        "structural_labels": list(taxonomy.structural_labels),
        "categories": {
            name: {"classes": list(c.classes), "affordances": list(c.affordances)}
            for name, c in taxonomy.categories.items()
        },
    }


@dataclass(frozen=True, slots=True)
class Comparison:
    """How a taxonomy read today (`reference`) stands to the one a model was trained with."""

    conflicts: list[str]  # changes to what the model was trained with
    new_categories: dict[str, tuple[str, ...]] = field(default_factory=dict)  # name → classes
    new_classes: tuple[str, ...] = ()
    new_room_types: tuple[str, ...] = ()

    def notes(self, model: str) -> list[str]:
        """One line per addition the model does not know."""
        out = [
            f"taxonomy category {name!r} (classes {', '.join(classes)}) is unknown to model "
            f"{model}: objects of those classes get no estimate until a model is retrained "
            "with it"
            for name, classes in self.new_categories.items()
        ]
        if self.new_classes:
            out.append(
                f"taxonomy class(es) {', '.join(self.new_classes)} are unknown to model "
                f"{model}: objects of them are read as unknown"
            )
        if self.new_room_types:
            out.append(
                f"room type(s) {', '.join(self.new_room_types)} are unknown to model {model}: "
                "rooms of them are read as of no known type"
            )
        return out


def compare(record: dict[str, Any], reference: Taxonomy) -> Comparison:
    """Compare a checkpoint's taxonomy record with `reference`."""
    conflicts: list[str] = []
    classes = list(record["classes"])
    missing = [c for c in classes if c not in reference.classes]
    if missing:
        conflicts.append(f"class(es) {missing} are missing")
    if list(record["structural_labels"]) != list(reference.structural_labels):
        conflicts.append(
            f"structural labels are {list(reference.structural_labels)}, "
            f"not {list(record['structural_labels'])}"
        )
    trained = record["categories"]
    for name, cat in trained.items():
        now = reference.categories.get(name)
        if now is None:
            conflicts.append(f"category {name!r} is missing")
            continue
        for key in ("affordances", "classes"):
            if list(getattr(now, key)) != list(cat[key]):
                conflicts.append(
                    f"category {name!r} has {key} {list(getattr(now, key))}, not {list(cat[key])}"
                )
    new_categories = {
        name: c.classes for name, c in reference.categories.items() if name not in trained
    }
    new_classes = tuple(c for c in reference.classes if c not in classes)
    return Comparison(conflicts, new_categories, new_classes)


def trained_taxonomy(record: dict[str, Any], reference: Taxonomy, source: str) -> Taxonomy:
    """The taxonomy of `record`, with questions, nouns and phrases from `reference` (which must
    not conflict with it)."""
    categories = {}
    for name, cat in record["categories"].items():
        now = reference.categories[name]
        phrases = {a: list(p) for a, p in now.phrases.items()}
        categories[name] = {
            **cat,
            "question": now.question,
            "nouns": list(now.nouns),
            "phrases": phrases,
        }
    data = {**record, "categories": categories}
    return parse_taxonomy(data, source=source)


def trained_room_types(
    names: list[str], reference: RoomTypes, source: str
) -> tuple[RoomTypes, list[str], tuple[str, ...]]:
    """The room types `names` (a checkpoint's), with synonyms from `reference`: (room types,
    conflicts, the reference's types the model does not know)."""
    missing = [n for n in names if n not in reference.names]
    conflicts = [f"room type(s) {missing} are missing"] if missing else []
    types = {n: {"synonyms": list(reference.synonyms.get(n, ()))} for n in names}
    new = tuple(n for n in reference.names if n not in names)
    return parse_room_types({"types": types}, source=source), conflicts, new


def restricted_mapping(mapping: RawMapping, taxonomy: Taxonomy) -> RawMapping:
    """`mapping` read against `taxonomy` (a model's, which `mapping.taxonomy` may extend):
    raw names of classes it lacks are left out, and affordances of categories it lacks."""
    entries = []
    for e in mapping.entries.values():
        if e.cls != DROP and e.cls not in taxonomy.classes:
            continue
        cat = taxonomy.category_of(e.cls) if e.cls != DROP else None
        affordances = e.affordances if cat is not None else ()
        entries.append(RawEntry(e.raw_name, e.cls, affordances, e.note, e.line))
    return RawMapping(entries, taxonomy)
