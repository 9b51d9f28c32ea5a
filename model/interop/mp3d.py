"""Matterport3D house-segmentation files (`.house`) into our `SceneGraph`."""

from __future__ import annotations

import itertools
import os
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph, SceneGraphError
from model.interop.extras import import_extra
from model.taxonomy.raw_mapping import LabelSource, RawMapping, load_raw_mapping

DEFAULT_REGION_LABELS_PATH = Path(__file__).with_name("mp3d_region_labels.tsv")
UNLABELLED_CODES = frozenset({"-", "z", "Z"})  # no label, other room, junk: labelled "room"
BUILDING_ID = "building"


class Mp3dHouseError(ValueError):
    """A house file could not be read; the message names the file and what was wrong."""


@dataclass(frozen=True, slots=True)
class Mp3dImportConfig:
    """How a house file is turned into a graph."""

    # Two rooms on one level are adjacent when their boxes overlap or are at most this far apart
    # along both x and y (metres). Boxes of rooms that share a wall are separated by the wall's
    # thickness: 0.01-0.23 m in the example house, where 0.1 m splits the rooms into three
    # unconnected groups and 0.2 m joins them. 0.25 m covers ordinary interior walls.
    # Sharing a wall does not prove a door.
    adjacency_tolerance_m: float = 0.25
    # Try the category's mpcat40 name when the raw name is not in the raw mapping.
    use_mpcat40_fallback: bool = True
    region_labels_path: Path = DEFAULT_REGION_LABELS_PATH
    # Label each room with its region type (the v2 model reads room types); off: all "room".
    room_labels: bool = True
    # Keep the objects the mapping drops (walls, vents, ...) as object nodes labelled with their
    # raw name, as a robot's detector would report them (they resolve to no class).
    keep_dropped: bool = False


def load_region_labels(path: Path | str = DEFAULT_REGION_LABELS_PATH) -> dict[str, str]:
    """Region-type code → name, from the reviewed TSV (columns `code`, `name`)."""
    return dict(_region_labels_cached(str(Path(path).resolve())))


@lru_cache(maxsize=4)
def _region_labels_cached(path: str) -> tuple[tuple[str, str], ...]:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise Mp3dHouseError(f"{path}: {exc}") from exc
    rows: list[tuple[str, str]] = []
    header_seen = False
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split("\t")
        if not header_seen:
            header_seen = True
            if [c.strip() for c in cols[:2]] != ["code", "name"]:
                raise Mp3dHouseError(f"{path}:{lineno}: header must be 'code<TAB>name'")
            continue
        if len(cols) < 2 or not cols[0].strip() or not cols[1].strip():
            raise Mp3dHouseError(f"{path}:{lineno}: expected 'code<TAB>name', got {line!r}")
        rows.append((cols[0].strip(), cols[1].strip()))
    return tuple(rows)


# The header's counts, in order after `H name label` (Matterport3D's house file format).
HEADER_COUNTS = (
    "images",
    "panoramas",
    "vertices",
    "surfaces",
    "segments",
    "objects",
    "categories",
    "regions",
    "portals",
    "levels",
)
# The records the import reads, checked against the header: record type → header count.
CHECKED_RECORDS = {"R": "regions", "C": "categories", "O": "objects", "L": "levels"}
# The fields each record the import reads needs (after its type letter).
_MIN_FIELDS = {"R": 15, "C": 5, "O": 15}


def read_mp3d_info(path: str | os.PathLike[str]) -> dict[str, list[dict[str, Any]]]:
    """The parsed house file (`spark_dsg.mp3d.load_mp3d_info`). Raises Mp3dHouseError when its
    R, C, O or L records fall short of its `H` header's counts."""
    mp3d = import_extra("reading Matterport3D house files", "spark_dsg.mp3d")
    p = Path(path)
    if not p.is_file():
        raise Mp3dHouseError(f"{p}: no such house file")
    check_house_counts(p)
    try:
        info: dict[str, list[dict[str, Any]]] = mp3d.load_mp3d_info(str(p))
    except (ValueError, IndexError, UnicodeDecodeError) as exc:
        raise Mp3dHouseError(f"{p}: not a readable ASCII .house file ({exc})") from exc
    return info


def check_house_counts(path: Path) -> dict[str, int]:
    """The header's counts, once the record counts match them. Raises Mp3dHouseError."""
    try:
        text = path.read_text(encoding="ascii")
    except UnicodeDecodeError as exc:
        raise Mp3dHouseError(
            f"{path}: not an ASCII .house file (byte {exc.start} is not ASCII)"
        ) from exc
    except OSError as exc:
        raise Mp3dHouseError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    header: dict[str, int] | None = None
    found: Counter[str] = Counter()
    for number, line in enumerate(text.splitlines(), start=1):
        kind = line[:1]
        need = _MIN_FIELDS.get(kind)
        if need is not None and len(line.split()) - 1 < need:
            raise Mp3dHouseError(
                f"{path}:{number}: a short {kind} record ({len(line.split()) - 1} fields, "
                f"{need} needed): the file is cut or damaged"
            )
        if kind == "H" and header is None:
            fields = line.split()[3 : 3 + len(HEADER_COUNTS)]
            if len(fields) != len(HEADER_COUNTS) or not all(f.isdigit() for f in fields):
                raise Mp3dHouseError(
                    f"{path}: malformed header line (expected 'H name label' and "
                    f"{len(HEADER_COUNTS)} counts): {line[:120]!r}"
                )
            header = dict(zip(HEADER_COUNTS, map(int, fields), strict=True))
        elif kind in CHECKED_RECORDS:
            found[kind] += 1
    if header is None:
        what = "the file is empty" if not text.strip() else "it has no 'H' header line"
        raise Mp3dHouseError(f"{path}: not a Matterport3D .house file ({what})")
    wrong = [
        f"{header[name]} {name} ({kind} lines) but holds {found[kind]}"
        for kind, name in CHECKED_RECORDS.items()
        if found[kind] != header[name]
    ]
    if wrong:
        raise Mp3dHouseError(
            f"{path}: truncated or damaged: its header declares " + "; ".join(wrong)
        )
    return header


def load_mp3d_house(
    path: str | os.PathLike[str],
    config: Mp3dImportConfig | None = None,
    mapping: RawMapping | None = None,
) -> SceneGraph:
    """Read a Matterport3D `.house` file into our graph (rules: docs/formats.md)."""
    info = read_mp3d_info(path)
    try:
        return mp3d_info_to_graph(info, config, mapping, source=Path(path).name)
    except (IndexError, KeyError, TypeError, ValueError) as exc:  # a short or garbled record
        if isinstance(exc, SceneGraphError):
            raise
        raise Mp3dHouseError(
            f"{path}: a malformed record ({type(exc).__name__}: {str(exc)[:200]})"
        ) from exc


def mp3d_info_to_graph(
    info: Mapping[str, Sequence[Mapping[str, Any]]],
    config: Mp3dImportConfig | None = None,
    mapping: RawMapping | None = None,
    source: str = "",
) -> SceneGraph:
    """Build the graph from parsed house-file info (`R`, `C` and `O` records)."""
    cfg = config or Mp3dImportConfig()
    raw_mapping = mapping or load_raw_mapping()
    region_names = load_region_labels(cfg.region_labels_path)

    nodes: list[Node] = [Node(BUILDING_ID, Layer.BUILDING, "building")]
    edges: list[Edge] = []
    rooms: dict[int, Node] = {}
    boxes: dict[int, tuple[list[float], list[float], int]] = {}
    for region in info.get("R", []):
        index = int(region["region_index"])
        lo = [float(v) for v in region["bbox_min"]]
        hi = [float(v) for v in region["bbox_max"]]
        level = int(region["level_index"])
        code = str(region["label"])
        name = region_names.get(code, code)
        centre = ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2)
        meta = {
            "mp3d_region_label": name,
            "mp3d_region_code": code,
            "mp3d_region_index": index,
            "mp3d_level": level,
            "bbox_min": lo,
            "bbox_max": hi,
        }
        room_label = name if cfg.room_labels and code not in UNLABELLED_CODES else "room"
        room = Node(f"R({index})", Layer.ROOM, room_label, centre, None, meta)
        rooms[index] = room
        boxes[index] = (lo, hi, level)
        nodes.append(room)
        edges.append(Edge(BUILDING_ID, room.id))

    categories = {int(c["category_index"]): c for c in info.get("C", [])}
    counts: Counter[str] = Counter()
    dropped: Counter[str] = Counter()
    for obj in info.get("O", []):
        counts["objects_total"] += 1
        cat = categories.get(int(obj["category_index"]))
        if cat is None:
            counts["objects_without_category"] += 1
            continue
        raw = str(cat["category_mapping_name"]).replace("#", " ")
        mpcat40 = str(cat["mpcat40_name"]).replace("#", " ")
        label, outcome = _resolve(raw, mpcat40, raw_mapping, cfg.use_mpcat40_fallback)
        if label is None:
            counts["objects_dropped"] += 1
            dropped[raw] += 1
            if not cfg.keep_dropped:
                continue
            label = raw  # kept as an object that resolves to no class (counted as dropped)
        else:
            counts[f"objects_{outcome}"] += 1
        index = int(obj["object_index"])
        region_index = int(obj["region_index"])
        parent = rooms.get(region_index)
        if parent is None:
            counts["objects_outside_rooms"] += 1
        pos = [float(v) for v in obj["pos"]]
        meta = {"mp3d_object_index": index, "mp3d_mpcat40": mpcat40}
        node = Node(f"O({index})", Layer.OBJECT, label, (pos[0], pos[1], pos[2]), raw, meta)
        nodes.append(node)
        edges.append(Edge(parent.id if parent is not None else BUILDING_ID, node.id))

    adjacent = _adjacent_rooms(boxes, cfg.adjacency_tolerance_m)
    edges += [Edge(rooms[a].id, rooms[b].id, Relation.ADJACENT) for a, b in adjacent]

    summary: dict[str, Any] = {
        "rooms": len(rooms),
        "objects_total": counts["objects_total"],
        "objects_mapped": counts["objects_mapped"] + counts["objects_mpcat40"],
        "objects_mapped_via_mpcat40": counts["objects_mpcat40"],
        "objects_unknown": counts["objects_unknown"],
        "objects_dropped": counts["objects_dropped"],
        "objects_without_category": counts["objects_without_category"],
        "objects_outside_rooms": counts["objects_outside_rooms"],
        "adjacent_edges": len(adjacent),
        "dropped_categories": dict(sorted(dropped.items())),
    }
    metadata = {
        "source_format": "mp3d",
        "mp3d_house": source,
        "mp3d_levels": sorted({level for _, _, level in boxes.values()}),
        "mp3d_adjacency_tolerance_m": cfg.adjacency_tolerance_m,
        "mp3d_counts": summary,
    }
    return SceneGraph(nodes, edges, metadata)


def _resolve(raw: str, mpcat40: str, mapping: RawMapping, fallback: bool) -> tuple[str | None, str]:
    """(label or None when dropped, outcome): outcome is mapped / mpcat40 / unknown / dropped."""
    res = mapping.resolve(raw)
    if res.source is LabelSource.DROPPED:
        return None, "dropped"
    if res.cls is not None:
        return res.cls, "mapped"
    if fallback and mpcat40:
        res40 = mapping.resolve(mpcat40)
        if res40.source is LabelSource.DROPPED:
            return None, "dropped"
        if res40.cls is not None:
            return res40.cls, "mpcat40"
    return raw, "unknown"


def _adjacent_rooms(
    boxes: Mapping[int, tuple[list[float], list[float], int]], tolerance: float
) -> list[tuple[int, int]]:
    """Region index pairs (a < b) on one level whose x-y boxes overlap or are within `tolerance`."""
    out: list[tuple[int, int]] = []
    for a, b in itertools.combinations(sorted(boxes), 2):
        (lo_a, hi_a, level_a), (lo_b, hi_b, level_b) = boxes[a], boxes[b]
        near = all(
            lo_a[k] - tolerance <= hi_b[k] and lo_b[k] - tolerance <= hi_a[k] for k in (0, 1)
        )
        if level_a == level_b and near:
            out.append((a, b))
    return out
