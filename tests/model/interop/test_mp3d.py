"""Matterport3D `.house` files → our graph: rooms, objects, classes, drops, adjacency."""

from __future__ import annotations

import math
import sys
from collections import Counter
from pathlib import Path

import pytest

from model.graph.scene_graph import Layer, SceneGraph
from model.interop.extras import MissingExtraError
from model.interop.mp3d import Mp3dHouseError, Mp3dImportConfig, load_mp3d_house
from model.paths import data_dir, mp3d_example_house
from model.taxonomy.taxonomy import load_taxonomy
from tests.model.interop.mappings import small_mapping

try:
    import spark_dsg.mp3d as _mp3d
except ImportError:  # the optional extra is absent: only the missing-extra test runs
    _mp3d = None

requires_dsg = pytest.mark.skipif(_mp3d is None, reason="spark_dsg (ceci-planner[hydra]) missing")


def region(index: int, level: int, code: str, lo: tuple[float, ...], hi: tuple[float, ...]) -> str:
    centre = [(a + b) / 2 for a, b in zip(lo, hi, strict=True)]
    nums = " ".join(str(v) for v in (*centre, *lo, *hi, hi[2] - lo[2]))
    return f"R  {index} {level}  0 0  {code}  {nums}  0 0 0 0"


def write_house(path: Path, gap: float) -> Path:
    """Three regions: R(0) and R(1) `gap` apart on level 0, R(2) over R(0) on level 1."""
    lines = [
        "ASCII 1.1",
        region(0, 0, "k", (0.0, 0.0, 0.0), (4.0, 4.0, 2.5)),
        region(1, 0, "b", (4.0 + gap, 0.0, 0.0), (8.0, 4.0, 2.5)),
        region(2, 1, "o", (0.0, 0.0, 3.0), (4.0, 4.0, 5.5)),
        "C  0  1 office#chair  3 chair  0 0 0 0 0",
        "C  1  2 wall  1 wall  0 0 0 0 0",
        "C  2  3 remove  0 void  0 0 0 0 0",
        "C  3  4 desk#lamp  28 lighting  0 0 0 0 0",
        "C  4  5 big#sofa  10 sofa  0 0 0 0 0",
        "O  0 0 0  1 1 0.5  1 0 0  0 1 0  0.3 0.3 0.5  0 0 0 0 0 0 0 0",
        "O  1 0 1  0 2 1.2  1 0 0  0 0 1  2 0.1 1.2  0 0 0 0 0 0 0 0",
        "O  2 1 2  5 1 0.5  1 0 0  0 1 0  0.1 0.1 0.1  0 0 0 0 0 0 0 0",
        "O  3 1 3  6 2 0.8  1 0 0  0 1 0  0.1 0.1 0.2  0 0 0 0 0 0 0 0",
        "O  4 1 4  7 3 0.4  1 0 0  0 1 0  1.0 0.5 0.4  0 0 0 0 0 0 0 0",
        "O  5 7 0  9 9 0.5  1 0 0  0 1 0  0.3 0.3 0.5  0 0 0 0 0 0 0 0",
        "O  6 0 -1  2 2 0.5  1 0 0  0 1 0  0.3 0.3 0.5  0 0 0 0 0 0 0 0",
    ]
    path.write_text("\n".join([lines[0], house_header(lines[1:]), *lines[1:]]) + "\n")
    return path


def house_header(records: list[str]) -> str:
    """The `H` line declaring the counts of `records` (images ... levels, the house format)."""
    n = Counter(line[:1] for line in records)
    counts = (0, 0, n["V"], n["S"], n["E"], n["O"], n["C"], n["R"], n["P"], n["L"])
    return "H  -  -  " + " ".join(map(str, counts)) + "  0 0 0 0 0  0 0 0 1 1 1  0 0 0 0 0"


@requires_dsg
def test_tiny_house_rooms_objects_and_counts(tmp_path: Path) -> None:
    g = load_mp3d_house(write_house(tmp_path / "tiny.house", 0.05), mapping=small_mapping())
    rooms = {n.id: n for n in g.nodes_in(Layer.ROOM)}
    assert set(rooms) == {"R(0)", "R(1)", "R(2)"}
    assert rooms["R(0)"].position == (2.0, 2.0, 1.25)  # bbox centre
    assert rooms["R(0)"].label == "kitchen"  # the region type: the model reads room types
    assert rooms["R(0)"].metadata["mp3d_region_label"] == "kitchen"
    plain = load_mp3d_house(
        write_house(tmp_path / "plain.house", 0.05),
        Mp3dImportConfig(room_labels=False),
        small_mapping(),
    )
    assert {r.label for r in plain.nodes_in(Layer.ROOM)} == {"room"}
    assert rooms["R(2)"].metadata["mp3d_level"] == 1
    assert all(g.parent(r) == "building" for r in rooms)

    objects = {n.id: n for n in g.nodes_in(Layer.OBJECT)}
    assert set(objects) == {"O(0)", "O(3)", "O(4)", "O(5)"}  # wall, remove, no category skipped
    assert (objects["O(0)"].label, objects["O(0)"].raw_label) == ("chair", "office chair")
    assert objects["O(0)"].position == (1.0, 1.0, 0.5)  # oriented-box centre
    assert (objects["O(3)"].label, objects["O(3)"].raw_label) == ("desk lamp", "desk lamp")
    assert (objects["O(4)"].label, objects["O(4)"].raw_label) == ("sofa", "big sofa")  # mpcat40
    assert g.room_of("O(0)") == "R(0)" and g.room_of("O(4)") == "R(1)"
    assert g.parent("O(5)") == "building"  # region 7 does not exist

    counts = g.metadata["mp3d_counts"]
    assert counts == {
        "rooms": 3,
        "objects_total": 7,
        "objects_mapped": 3,
        "objects_mapped_via_mpcat40": 1,
        "objects_unknown": 1,
        "objects_dropped": 2,
        "objects_without_category": 1,
        "objects_outside_rooms": 1,
        "adjacent_edges": 1,
        "dropped_categories": {"remove": 1, "wall": 1},
    }
    kept = load_mp3d_house(
        write_house(tmp_path / "kept.house", 0.05),
        Mp3dImportConfig(keep_dropped=True),
        small_mapping(),
    )
    extra = {n.id for n in kept.nodes} - {n.id for n in g.nodes}
    assert sorted(kept.node(i).label for i in extra) == ["remove", "wall"]
    assert all(kept.node(i).raw_label == kept.node(i).label for i in extra)
    assert kept.metadata["mp3d_counts"] == counts


@requires_dsg
@pytest.mark.parametrize(
    ("gap", "tolerance", "adjacent"),
    [(-0.3, 0.0, True), (0.0, 0.0, True), (0.05, 0.1, True), (0.2, 0.1, False), (0.2, 0.25, True)],
)
def test_adjacency_follows_box_gap_and_tolerance(
    tmp_path: Path, gap: float, tolerance: float, adjacent: bool
) -> None:
    config = Mp3dImportConfig(adjacency_tolerance_m=tolerance)
    g = load_mp3d_house(write_house(tmp_path / "h.house", gap), config, small_mapping())
    pairs = {frozenset((e.source, e.target)) for e in g.adjacent_edges()}
    # R(2) overlaps R(0) in x-y but lies on another level: never adjacent.
    assert pairs == ({frozenset(("R(0)", "R(1)"))} if adjacent else set())


@requires_dsg
def test_mpcat40_fallback_can_be_turned_off(tmp_path: Path) -> None:
    config = Mp3dImportConfig(use_mpcat40_fallback=False)
    g = load_mp3d_house(write_house(tmp_path / "h.house", 0.0), config, small_mapping())
    assert g.node("O(4)").label == "big sofa"
    assert g.node("O(2)").label == "remove"  # its mpcat40 'void' would have dropped it


@requires_dsg
def test_unreadable_house_raises_mp3d_error(tmp_path: Path) -> None:
    with pytest.raises(Mp3dHouseError, match="no such house file"):
        load_mp3d_house(tmp_path / "missing.house")
    bad = tmp_path / "bad.house"
    region_line = "R  zero 0 0 0 a  1 1 1  0 0 0  2 2 2  2  0 0 0 0"
    bad.write_text("ASCII 1.1\n" + house_header([region_line]) + "\n" + region_line + "\n")
    with pytest.raises(Mp3dHouseError, match="not a readable"):
        load_mp3d_house(bad)


def test_missing_spark_dsg_raises_error_naming_the_extra(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setitem(sys.modules, "spark_dsg", None)
    monkeypatch.setitem(sys.modules, "spark_dsg.mp3d", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'ceci-planner\[hydra\]'"):
        load_mp3d_house(tmp_path / "any.house")


# ----------------------------------------------------------------------------- real house
def real_house() -> Path:
    root = data_dir()
    house = mp3d_example_house(root) if root is not None else None
    if house is None or not house.is_file():
        pytest.skip("Matterport3D example house not available (set CECI_DATA_DIR)")
    return house


@requires_dsg
def test_real_house_gives_ten_rooms_plausible_objects_and_adjacency() -> None:
    g = load_mp3d_house(real_house())
    taxonomy = load_taxonomy()
    rooms = g.nodes_in(Layer.ROOM)
    objects = g.nodes_in(Layer.OBJECT)
    assert len(rooms) == 10
    assert len({r.metadata["mp3d_region_label"] for r in rooms}) >= 6
    for n in g.nodes:
        if n.layer is not Layer.BUILDING:
            assert n.position is not None and all(math.isfinite(v) for v in n.position)
    # Every object is a taxonomy class or an unknown raw name, and sits in a room.
    for o in objects:
        assert o.label in taxonomy.classes or o.label == o.raw_label
        assert g.room_of(o.id) is not None
    classes = Counter(o.label for o in objects if o.label in taxonomy.classes)
    assert classes["chair"] >= 5 and {"toilet", "sink", "bed"} <= set(classes)
    counts = g.metadata["mp3d_counts"]
    assert counts["objects_total"] == 187
    assert (
        counts["objects_mapped"]
        + counts["objects_unknown"]
        + counts["objects_dropped"]
        + counts["objects_without_category"]
        == 187
    )
    pairs = [frozenset((e.source, e.target)) for e in g.adjacent_edges()]
    assert pairs and len(set(pairs)) == len(pairs)  # one edge per pair
    assert counts["adjacent_edges"] == len(pairs)


@requires_dsg
def test_real_house_rooms_form_one_connected_group() -> None:
    g = load_mp3d_house(real_house())
    reached = {"R(0)"}
    frontier = ["R(0)"]
    neighbours: dict[str, set[str]] = {}
    for e in g.adjacent_edges():
        neighbours.setdefault(e.source, set()).add(e.target)
        neighbours.setdefault(e.target, set()).add(e.source)
    while frontier:
        for nxt in neighbours.get(frontier.pop(), set()) - reached:
            reached.add(nxt)
            frontier.append(nxt)
    assert reached == {r.id for r in g.nodes_in(Layer.ROOM)}


@requires_dsg
def test_real_house_json_round_trips(tmp_path: Path) -> None:
    g = load_mp3d_house(real_house())
    assert SceneGraph.from_dict(g.to_dict()).to_dict() == g.to_dict()


@requires_dsg
@pytest.mark.parametrize(
    ("cut", "says"),
    [
        (lambda lines: lines[:-3], r"7 objects \(O lines\) but holds 4"),
        (lambda lines: [], r"the file is empty"),
        (lambda lines: lines[:1], r"no 'H' header line"),
        (lambda lines: [lines[0], *lines[2:]], r"no 'H' header line"),
        (lambda lines: [lines[0], "H - - 1 2 3", *lines[2:]], r"malformed header line"),
        (lambda lines: [*lines[:-1], lines[-1][:12]], r":17: a short O record"),
    ],
    ids=["truncated", "empty", "header-only-line", "no-header", "short-header", "cut-mid-line"],
)
def test_truncated_or_damaged_house_files_are_refused(
    tmp_path: Path, cut: object, says: str
) -> None:
    full = write_house(tmp_path / "full.house", 0.05).read_text().splitlines()
    damaged = tmp_path / "damaged.house"
    damaged.write_text("\n".join(cut(full)) + ("\n" if cut(full) else ""))  # type: ignore[operator]
    with pytest.raises(Mp3dHouseError, match=says) as info:
        load_mp3d_house(damaged, mapping=small_mapping())
    assert "damaged.house" in str(info.value)


@requires_dsg
def test_the_example_house_matches_its_header() -> None:
    house = mp3d_example_house(data_dir())
    if house is None or not house.is_file():
        pytest.skip("the Matterport3D example house is not in the data directory")
    from model.interop.mp3d import check_house_counts

    counts = check_house_counts(house)
    graph = load_mp3d_house(house)
    assert graph.metadata["mp3d_counts"]["objects_total"] == counts["objects"]
    assert graph.metadata["mp3d_counts"]["rooms"] == counts["regions"]
