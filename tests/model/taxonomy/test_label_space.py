"""Hydra label spaces: the YAML layout, inline mappings, a folder picked by name, precedence, and
a clear error naming the file and line (or key) for each kind of bad input."""

from __future__ import annotations

from pathlib import Path

import pytest

from model.taxonomy.label_space import (
    LabelSpace,
    LabelSpaceError,
    label_space_from_mapping,
    load_label_space,
    load_label_spaces,
    parse_label_space,
    pick_label_space,
)

HYDRA_STYLE = """\
---
total_semantic_labels: 3
dynamic_labels: []
object_labels: [1, 2]
label_names:
  - {label: 0, name: void}
  - {label: 1, name: chair}
  - {label: 2, name: "  chest_of_drawers "}
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text, encoding="utf-8")
    return path


def test_hydra_layout_reads_label_names_and_ignores_other_keys(tmp_path: Path) -> None:
    space = load_label_space(write(tmp_path, "mpcat40_label_space.yaml", HYDRA_STYLE))
    assert dict(space.names) == {0: "void", 1: "chair", 2: "chest_of_drawers"}
    assert space.name == "mpcat40"  # the file's stem less Hydra's `_label_space`
    assert space.source == str(tmp_path / "mpcat40_label_space.yaml")


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("- {label: 1, name: chair}\n", ["expected a mapping", "got a list"]),
        ("just text\n", ["expected a mapping", "scalar 'just text'"]),
        ("", ["expected a mapping", "got empty"]),
        ("names: []\n", ["no 'label_names' key"]),
        ("label_names: {label: 1, name: chair}\n", ["line 1", "must be a list"]),
        (
            "label_names:\n  - {label: 1, name: chair}\n  - {label: 1, name: seat}\n",
            ["line 3 (label_names[1])", "duplicate label id 1 (first on line 2)"],
        ),
        ("label_names:\n  - {label: one, name: chair}\n", ["line 2", "'one' is not an integer"]),
        ("label_names:\n  - {label: 1.5, name: chair}\n", ["line 2", "1.5 is not an integer"]),
        ("label_names:\n  - {label: true, name: chair}\n", ["line 2", "True is not an integer"]),
        ("label_names:\n  - {label: -3, name: chair}\n", ["line 2", "-3 is negative"]),
        ("label_names:\n  - {label: 4, name: ''}\n", ["line 2", "name of label 4 is empty"]),
        ("label_names:\n  - {label: 4, name: '   '}\n", ["line 2", "name of label 4 is empty"]),
        ("label_names:\n  - {label: 4}\n", ["line 2", "missing key 'name'"]),
        ("label_names:\n  - chair\n", ["line 2", "expected {label: ID, name: NAME}"]),
        ("label_names: [\n", ["line 2", "not valid YAML"]),
    ],
)
def test_bad_files_name_the_file_and_line(tmp_path: Path, text: str, fragments: list[str]) -> None:
    path = write(tmp_path, "bad.yaml", text)
    with pytest.raises(LabelSpaceError) as info:
        load_label_space(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_every_bad_entry_is_reported_at_once() -> None:
    text = "label_names:\n  - {label: x, name: a}\n  - {label: 2, name: ''}\n  - {label: 3, name: ok}\n"
    with pytest.raises(LabelSpaceError) as info:
        parse_label_space(text, "f.yaml", "f")
    assert [p.split(":")[0] for p in info.value.problems] == [
        "f.yaml line 2 (label_names[0])",
        "f.yaml line 3 (label_names[1])",
    ]


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda d: d / "missing.yaml", "no such file"),
        (lambda d: d, "a folder, not a file"),
    ],
)
def test_missing_file_is_an_error(tmp_path: Path, make, fragment: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(LabelSpaceError, match=fragment):
        load_label_space(make(tmp_path))


def test_not_utf8_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "latin.yaml"
    path.write_bytes(b"label_names:\n  - {label: 1, name: caf\xe9}\n")
    with pytest.raises(LabelSpaceError, match="not UTF-8"):
        load_label_space(path)


def test_inline_mapping_takes_integer_keys_and_names_each_bad_key() -> None:
    space = label_space_from_mapping({"5": "chair", 16: " table "})
    assert dict(space.names) == {5: "chair", 16: "table"}
    with pytest.raises(LabelSpaceError) as info:
        label_space_from_mapping({"five": "chair", "7": "", "8": 3, "-1": "x", "1.0": "y"})
    message = str(info.value)
    for fragment in (
        "labelspace['five']: label id 'five' is not an integer",
        "labelspace['7']: name of label 7 is empty",
        "labelspace['8']: name of label 8 must be text",
        "labelspace['-1']",
        "labelspace['1.0']",
    ):
        assert fragment in message


def test_folder_picks_files_by_name(tmp_path: Path) -> None:
    write(tmp_path, "mpcat40_label_space.yaml", HYDRA_STYLE)
    write(tmp_path, "apartment.yml", "label_names:\n  - {label: 7, name: lamp}\n")
    write(tmp_path, "notes.txt", "not a label space")
    spaces = load_label_spaces(tmp_path)
    assert spaces.default is None  # a folder names no default
    assert sorted(s.name for s in spaces) == ["apartment", "mpcat40"]
    assert spaces.get("mpcat40").names[1] == "chair"
    assert spaces.get("mpcat40_label_space").names[1] == "chair"  # Hydra's file name works too
    assert spaces.get("apartment").names[7] == "lamp"
    with pytest.raises(LabelSpaceError, match=r"no label space named 'ade20k'.*apartment, mpcat40"):
        spaces.get("ade20k")


def test_folder_with_a_bad_file_names_it(tmp_path: Path) -> None:
    write(tmp_path, "good.yaml", HYDRA_STYLE)
    bad = write(
        tmp_path, "bad.yaml", "label_names:\n  - {label: 1, name: a}\n  - {label: 1, name: b}\n"
    )
    with pytest.raises(LabelSpaceError, match=f"{bad} line 3"):
        load_label_spaces(tmp_path)


def test_empty_or_missing_folder_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(LabelSpaceError, match="no label-space file"):
        load_label_spaces(tmp_path)
    with pytest.raises(LabelSpaceError, match="no such file or folder"):
        load_label_spaces(tmp_path / "nowhere")


def test_a_file_is_the_default_and_is_picked_by_its_name(tmp_path: Path) -> None:
    spaces = load_label_spaces(write(tmp_path, "apartment.yaml", HYDRA_STYLE))
    assert spaces.default is not None and spaces.default.names[1] == "chair"
    assert spaces.get("apartment") is spaces.default


def test_request_label_space_comes_before_the_configured_one(tmp_path: Path) -> None:
    configured = load_label_spaces(write(tmp_path, "apartment.yaml", HYDRA_STYLE))
    inline = LabelSpace("request", {1: "lamp"})
    assert pick_label_space(inline, configured) is inline
    assert pick_label_space("apartment", configured) is configured.default
    assert pick_label_space(None, configured) is configured.default
    assert pick_label_space(None, None) is None
    with pytest.raises(LabelSpaceError, match="no label spaces are"):
        pick_label_space("mpcat40", None)
    with pytest.raises(LabelSpaceError, match="no label space named 'mpcat40'"):
        pick_label_space("mpcat40", configured)
