"""Node ids that look alike: invisible characters and Unicode normalization."""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Sequence

# Every code point of category Cf (Unicode 15.1); tests/model/graph/test_names.py checks this
# list against `unicodedata`.
_FORMAT_RANGES = (
    (0x00AD, 0x00AD),
    (0x0600, 0x0605),
    (0x061C, 0x061C),
    (0x06DD, 0x06DD),
    (0x070F, 0x070F),
    (0x0890, 0x0891),
    (0x08E2, 0x08E2),
    (0x180E, 0x180E),
    (0x200B, 0x200F),
    (0x202A, 0x202E),
    (0x2060, 0x2064),
    (0x2066, 0x206F),
    (0xFEFF, 0xFEFF),
    (0xFFF9, 0xFFFB),
    (0x110BD, 0x110BD),
    (0x110CD, 0x110CD),
    (0x13430, 0x1343F),
    (0x1BCA0, 0x1BCA3),
    (0x1D173, 0x1D17A),
    (0xE0001, 0xE0001),
    (0xE0020, 0xE007F),
)
FORMAT_CHARS = re.compile(
    "[" + "".join(f"{re.escape(chr(lo))}-{re.escape(chr(hi))}" for lo, hi in _FORMAT_RANGES) + "]"
)


def invisible_problem(node_id: str) -> str | None:
    """Why an id holds an invisible format character, or None."""
    if node_id.isascii():
        return None
    bad = FORMAT_CHARS.search(node_id)
    if bad is None:
        return None
    char = bad.group()
    name = unicodedata.name(char, "unnamed")
    return (
        f"id contains the invisible format character U+{ord(char):04X} ({name}) at index "
        f"{bad.start()}; ids must not hold invisible characters (they would look like another id)"
    )


def ids_visible(ids: Sequence[str]) -> bool:
    """Whether no id holds an invisible format character (fast for ASCII ids)."""
    text = "".join(ids)
    return text.isascii() or FORMAT_CHARS.search(text) is None


def normalization_clashes(ids: Sequence[str], index: dict[str, int]) -> list[tuple[int, int]]:
    """(row, row of the earlier id) for each id equal to an earlier, different id once
    NFC-normalized; `index` maps each id to its first row. Fast when every id is ASCII."""
    if "".join(ids).isascii():
        return []
    seen: dict[str, int] = {}
    out = []
    for i, nid in enumerate(ids):
        if not isinstance(nid, str) or index.get(nid) != i:
            continue  # not an id, or an exact duplicate (reported as such)
        key = nid if nid.isascii() else unicodedata.normalize("NFC", nid)
        first = seen.setdefault(key, i)
        if first != i:
            out.append((i, first))
    return out
