"""Room types, read from `model/taxonomy/room_types.toml`: the optional room input of the model."""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from model.taxonomy.taxonomy import label_key, read_toml

DEFAULT_ROOM_TYPES_PATH = Path(__file__).with_name("room_types.toml")
# A composite label names at most this many types (HM3D's ties join up to 4); later ones are
# left out.
MAX_TYPES_PER_ROOM = 4
# What joins the parts of a composite label, after an optional "Tie:" prefix (HM3D).
_TIE_PREFIX = re.compile(r"^\s*tie\s*:", re.IGNORECASE)
_JOINERS = re.compile(r"&|\+|,|;|/|\band\b|\bor\b", re.IGNORECASE)


class RoomTypesError(ValueError):
    """The room-type file is malformed; the message says where."""


@dataclass(frozen=True, slots=True, eq=False)
class RoomTypes:
    """The room types in input order and the label keys that name each."""

    names: tuple[str, ...]
    synonyms: dict[str, tuple[str, ...]]  # type → its synonyms as written
    source: str
    _keys: dict[str, int]  # label_key of a name or synonym → type index

    def index(self, label: str) -> int:
        """The type index a room label names, or -1 when it names none (or a composite)."""
        return self._keys.get(label_key(label), -1)

    def indices(self, label: str) -> tuple[int, ...]:
        """The type indices a room label names: one, the distinct ones of a composite whose every
        part is a type (at most MAX_TYPES_PER_ROOM), else ()."""
        i = self.index(label)
        if i >= 0:
            return (i,)
        parts = [p for p in _JOINERS.split(_TIE_PREFIX.sub("", label, count=1)) if p.strip()]
        found: list[int] = []
        for part in parts:
            j = self.index(part)
            if j < 0:
                return ()
            if j not in found:
                found.append(j)
        return tuple(found[:MAX_TYPES_PER_ROOM])

    def type_of(self, label: str) -> str | None:
        """The type a room label names, or None."""
        i = self.index(label)
        return self.names[i] if i >= 0 else None

    def __len__(self) -> int:
        return len(self.names)

    @property
    def sha256(self) -> str:
        """Hash of what a checkpoint depends on: the type names in order (not the synonyms)."""
        return hashlib.sha256(json.dumps(list(self.names)).encode()).hexdigest()


def parse_room_types(data: dict[str, Any], source: str = "<memory>") -> RoomTypes:
    """Validate a parsed room-type document: every name and synonym names one type only."""
    raw = data.get("types")
    if not isinstance(raw, dict) or not raw:
        raise RoomTypesError(f"{source}: expected a non-empty [types] table")
    names: list[str] = []
    synonyms: dict[str, tuple[str, ...]] = {}
    keys: dict[str, int] = {}
    problems: list[str] = []
    for i, (name, entry) in enumerate(raw.items()):
        where = f"types.{name}"
        syn = entry.get("synonyms", []) if isinstance(entry, dict) else None
        if not isinstance(syn, list) or not all(isinstance(s, str) and s.strip() for s in syn):
            problems.append(f"{where}.synonyms: expected a list of non-empty strings")
            continue
        names.append(name)
        synonyms[name] = tuple(syn)
        for word in (name, *syn):
            key = label_key(word)
            owner = keys.setdefault(key, i)
            if owner != i:
                problems.append(f"{where}: {word!r} already names {list(raw)[owner]!r}")
    if label_key("room") in keys:
        problems.append("'room' is the label of a room of no known type; it cannot name a type")
    if problems:
        raise RoomTypesError(f"{source}: " + "; ".join(problems))
    return RoomTypes(tuple(names), synonyms, source, keys)


def load_room_types(path: Path | str | None = None) -> RoomTypes:
    """Read and validate a room-type TOML file (default: the packaged one)."""
    p = Path(path) if path is not None else DEFAULT_ROOM_TYPES_PATH
    return _load_cached(str(p.resolve()))


@lru_cache(maxsize=8)
def _load_cached(path: str) -> RoomTypes:
    return parse_room_types(read_toml(path, RoomTypesError), source=path)
