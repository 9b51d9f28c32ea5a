"""Look-alike node ids are refused: invisible format characters, and ids equal once
NFC-normalized."""

from __future__ import annotations

import sys
import unicodedata

import pytest

from model.graph.document import explain
from model.graph.errors import SceneGraphError
from model.graph.names import FORMAT_CHARS
from model.graph.scene_graph import SceneGraph
from model.graph.types import DEFAULT_LIMITS


def rooms(*ids: str) -> dict[str, object]:
    return {"nodes": [{"id": i, "layer": "room", "label": "room"} for i in ids]}


def test_the_format_character_table_is_unicode_category_cf() -> None:
    """Every Cf character of this Python's Unicode database is matched, and nothing else that
    it assigns (the table may list characters newer than the database)."""
    cf = [c for c in range(sys.maxunicode + 1) if unicodedata.category(chr(c)) == "Cf"]
    assert all(FORMAT_CHARS.match(chr(c)) for c in cf)
    extra = [
        c
        for c in range(sys.maxunicode + 1)
        if FORMAT_CHARS.match(chr(c)) and unicodedata.category(chr(c)) not in ("Cf", "Cn")
    ]
    assert extra == []


@pytest.mark.parametrize(
    ("char", "name"),
    [
        ("\u200b", "ZERO WIDTH SPACE"),
        ("\u200d", "ZERO WIDTH JOINER"),
        ("\u202e", "RIGHT-TO-LEFT OVERRIDE"),
        ("\u2066", "LEFT-TO-RIGHT ISOLATE"),
        ("\ufeff", "ZERO WIDTH NO-BREAK SPACE"),
        ("\u00ad", "SOFT HYPHEN"),
    ],
)
def test_an_id_with_an_invisible_character_is_refused(char: str, name: str) -> None:
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_dict(rooms(f"kit{char}chen", "kitchen"), DEFAULT_LIMITS)
    (problem,) = info.value.problems
    assert problem.loc == ("nodes", 0, "id")
    assert f"U+{ord(char):04X} ({name}) at index 3" in problem.msg


def test_ids_equal_after_nfc_normalization_are_duplicates() -> None:
    nfc, nfd = "caf\u00e9", "cafe\u0301"
    assert nfc != nfd and unicodedata.normalize("NFC", nfd) == nfc
    for first, second in ((nfc, nfd), (nfd, nfc)):
        with pytest.raises(SceneGraphError) as info:
            SceneGraph.from_dict(rooms(first, second), DEFAULT_LIMITS)
        (problem,) = info.value.problems
        assert problem.loc == ("nodes", 1, "id")
        assert "another Unicode normalization form" in problem.msg


def test_a_compatibility_character_that_normalizes_to_ascii_clashes_too() -> None:
    kelvin = "\u212a1"  # KELVIN SIGN + "1", NFC "K1"
    with pytest.raises(SceneGraphError, match="normalization form"):
        SceneGraph.from_dict(rooms("K1", kelvin), DEFAULT_LIMITS)


def test_other_unicode_ids_and_labels_are_accepted() -> None:
    graph = SceneGraph.from_dict(rooms("küche", "厨房", "caf\u00e9"), DEFAULT_LIMITS)
    assert [n.id for n in graph.nodes] == ["küche", "厨房", "caf\u00e9"]
    # labels may hold a zero-width joiner (some scripts need it): only ids are identities
    label = SceneGraph.from_dict(
        {"nodes": [{"id": "r", "layer": "room", "label": "क्\u200dष"}]}, DEFAULT_LIMITS
    )
    assert label.nodes[0].label == "क्\u200dष"


def test_explain_names_the_invisible_character_by_index() -> None:
    problems = explain(rooms("a\u200bb"), DEFAULT_LIMITS)
    assert [p.loc for p in problems] == [("nodes", 0, "id")]
