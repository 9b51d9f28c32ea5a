"""The dataset cache file: one compressed `.npz` of plain arrays plus a JSON header (no pickle)."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from model.data.dataset import (
    SPLITS,
    DatasetError,
    DatasetSummary,
    HM3DDataset,
)
from model.data.encoding import EncodedGraph
from model.taxonomy.room_types import MAX_TYPES_PER_ROOM
from model.taxonomy.taxonomy import Taxonomy

FORMAT_NAME = "ceci-hm3d-dataset"
FORMAT_VERSION = 4  # 2: room truth; 3: composite room types; 4: room truth mask [N, A]

_NODE_KEYS = (
    "node_ids",
    "labels",
    "category",
    "room",
    "target",
    "has_target",
    "room_type",
    "room_label",
    "room_label_extra",
    "room_target",
    "has_room_target",
)


_FLAGS = 4  # columns of a split's `flags` array


def _pack_split(graphs: list[EncodedGraph], width: int) -> dict[str, np.ndarray]:
    """Concatenate a split's graphs into flat arrays with node/edge offsets (local indices)."""
    n_counts = [g.num_nodes for g in graphs]
    e_counts = [int(g.edge_index.shape[1]) for g in graphs]
    total = sum(n_counts)

    def cat(parts: list[np.ndarray], dtype: Any, shape: tuple[int, ...]) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype=dtype)

    def filled(name: str, fill: Any, dtype: Any, *tail: int) -> list[np.ndarray]:
        """Each graph's array `name`, or `fill` [N, *tail] where it has none."""
        return [
            v if (v := getattr(g, name)) is not None else np.full((g.num_nodes, *tail), fill, dtype)
            for g in graphs
        ]

    extra_width = MAX_TYPES_PER_ROOM - 1
    targets = filled("target", 0.0, np.float32, width)
    has = filled("has_target", False, bool)
    room_types = [t for g in graphs for t in (g.room_type or [""] * g.num_nodes)]
    room_labels = filled("room_label", -1, np.int64)
    room_extra = filled("room_label_extra", -1, np.int64, extra_width)
    room_targets = filled("room_target", 0.0, np.float32, width)
    has_room = filled("has_room_target", False, bool, width)
    return {
        "node_ptr": np.concatenate([[0], np.cumsum(n_counts, dtype=np.int64)]).astype(np.int64),
        "edge_ptr": np.concatenate([[0], np.cumsum(e_counts, dtype=np.int64)]).astype(np.int64),
        "node_ids": np.asarray([i for g in graphs for i in g.node_ids], dtype=np.str_),
        "labels": cat([g.labels for g in graphs], np.int64, (0,)),
        "category": cat([g.category for g in graphs], np.int64, (0,)),
        "room": cat([g.room for g in graphs], np.int64, (0,)),
        "edge_index": (
            np.concatenate([g.edge_index for g in graphs], axis=1).astype(np.int64)
            if graphs
            else np.zeros((2, 0), np.int64)
        ),
        "target": cat(targets, np.float32, (0, width)).reshape(total, width),
        "has_target": cat(has, np.bool_, (0,)),
        "room_type": np.asarray(room_types, dtype=np.str_),
        "room_label": cat(room_labels, np.int64, (0,)),
        "room_label_extra": cat(room_extra, np.int64, (0, extra_width)).reshape(total, extra_width),
        "room_target": cat(room_targets, np.float32, (0, width)).reshape(total, width),
        "has_room_target": cat(has_room, np.bool_, (0, width)).reshape(total, width),
        "scene_id": np.asarray([g.scene_id for g in graphs], dtype=np.str_),
        # [G, 4]: whether the graph had target arrays / room_type / room_label / room targets
        # (else None on load)
        "flags": np.asarray(
            [
                [
                    g.target is not None,
                    g.room_type is not None,
                    g.room_label is not None,
                    g.room_target is not None,
                ]
                for g in graphs
            ],
            dtype=np.bool_,
        ).reshape(-1, _FLAGS),
    }


def save_dataset(ds: HM3DDataset, path: Path) -> None:
    """Write the dataset to one compressed `.npz` (plain arrays and a JSON header; no pickle)."""
    widths = {g.target.shape[1] for s in SPLITS for g in ds.split(s) if g.target is not None}
    if len(widths) > 1:
        raise DatasetError(f"cannot save: graphs have different target widths {sorted(widths)}")
    width = widths.pop() if widths else 0
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "target_width": width,
        "summary": ds.summary.to_dict(),
        "warnings": {s: [g.warnings for g in ds.split(s)] for s in SPLITS},
    }
    arrays: dict[str, np.ndarray] = {"header": np.asarray(json.dumps(header), dtype=np.str_)}
    for s in SPLITS:
        for key, arr in _pack_split(ds.split(s), width).items():
            arrays[f"{s}.{key}"] = arr
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with open(p, "wb") as f:
        np.savez_compressed(f, **arrays)  # type: ignore[arg-type]


def load_dataset(path: Path, taxonomy: Taxonomy | None = None) -> HM3DDataset:
    """Read a cache written by `save_dataset`, validating format, version and array shapes."""
    p = Path(path)
    if not p.is_file():
        raise DatasetError(f"{p}: no dataset cache here; build one with `ceci dataset build`")
    try:
        with np.load(p, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DatasetError(f"{p}: not a readable dataset cache (.npz): {exc}") from exc
    header = _read_header(p, arrays)
    summary = DatasetSummary.from_dict(header["summary"])
    if taxonomy is not None and summary.taxonomy_sha256 != taxonomy.sha256:
        raise DatasetError(
            f"{p}: built with taxonomy {summary.taxonomy_sha256[:12]}, but the given taxonomy is "
            f"{taxonomy.sha256[:12]}; rebuild with `ceci dataset build`"
        )
    problems: list[str] = []
    out: dict[str, list[EncodedGraph]] = {}
    for s in SPLITS:
        warnings = header["warnings"].get(s, []) if isinstance(header["warnings"], dict) else []
        out[s] = _unpack_split(s, arrays, int(header["target_width"]), warnings, problems)
        if not problems and len(out[s]) != summary.graphs.get(s):
            problems.append(
                f"{s}: {len(out[s])} graphs stored but the summary says {summary.graphs.get(s)}"
            )
    if problems:
        raise DatasetError(f"{p}: corrupt dataset cache: " + "; ".join(problems[:20]))
    return HM3DDataset(out["train"], out["val"], out["test"], summary)


def _read_header(p: Path, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    if "header" not in arrays:
        raise DatasetError(f"{p}: no 'header' array; not a {FORMAT_NAME} cache")
    try:
        header = json.loads(str(arrays["header"]))
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{p}: header is not valid JSON: {exc}") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT_NAME:
        got = header.get("format") if isinstance(header, dict) else None
        raise DatasetError(f"{p}: format {got!r}, expected {FORMAT_NAME!r}")
    if header.get("version") != FORMAT_VERSION:
        raise DatasetError(
            f"{p}: format version {header.get('version')!r}, this code reads version "
            f"{FORMAT_VERSION}; rebuild with `ceci dataset build`"
        )
    for key in ("target_width", "summary", "warnings"):
        if key not in header:
            raise DatasetError(f"{p}: header lacks {key!r}")
    return header


def _unpack_split(
    s: str,
    arrays: dict[str, np.ndarray],
    width: int,
    warnings: list[list[str]],
    problems: list[str],
) -> list[EncodedGraph]:
    """Rebuild a split's graphs, appending every inconsistency found to `problems`."""
    keys = ("node_ptr", "edge_ptr", "edge_index", "scene_id", "flags", *_NODE_KEYS)
    missing = [f"{s}.{k}" for k in keys if f"{s}.{k}" not in arrays]
    if missing:
        problems.append(f"missing arrays {missing}")
        return []
    a = {k: arrays[f"{s}.{k}"] for k in keys}
    node_ptr, edge_ptr = a["node_ptr"], a["edge_ptr"]
    n_graphs = len(a["scene_id"])
    for name, ptr, length in (
        ("node_ptr", node_ptr, len(a["labels"])),
        ("edge_ptr", edge_ptr, a["edge_index"].shape[1] if a["edge_index"].ndim == 2 else -1),
    ):
        if (
            ptr.ndim != 1
            or len(ptr) != n_graphs + 1
            or ptr[0] != 0
            or ptr[-1] != length
            or np.any(np.diff(ptr) < 0)
        ):
            problems.append(f"{s}.{name} is not a valid offset array for {n_graphs} graphs")
    if a["edge_index"].ndim != 2 or a["edge_index"].shape[0] != 2:
        problems.append(f"{s}.edge_index has shape {a['edge_index'].shape}, expected [2, E]")
    total = len(a["labels"])
    for k in _NODE_KEYS:
        if len(a[k]) != total:
            problems.append(f"{s}.{k} has {len(a[k])} rows, expected {total}")
    for k in ("target", "room_target", "has_room_target"):
        if a[k].ndim != 2 or a[k].shape[1:] != (width,):
            problems.append(f"{s}.{k} has shape {a[k].shape}, expected [N, {width}]")
    extra_shape = (total, MAX_TYPES_PER_ROOM - 1)
    if a["room_label_extra"].shape != extra_shape:
        problems.append(
            f"{s}.room_label_extra has shape {a['room_label_extra'].shape}, expected "
            f"[N, {extra_shape[1]}]"
        )
    if a["flags"].shape != (n_graphs, _FLAGS):
        problems.append(f"{s}.flags has shape {a['flags'].shape}, expected [{n_graphs}, {_FLAGS}]")
    if problems:
        return []
    sizes = np.diff(node_ptr)  # [G]
    edge_graph = np.repeat(np.arange(n_graphs), np.diff(edge_ptr))  # [E]: graph of each edge
    bad_edges = (a["edge_index"] < 0) | (a["edge_index"] >= sizes[edge_graph])  # [2, E]
    if bad_edges.any():
        g = int(edge_graph[np.flatnonzero(bad_edges.any(axis=0))[0]])
        problems.append(f"{s} graph {g} ({a['scene_id'][g]}): edge_index out of range")
    node_graph = np.repeat(np.arange(n_graphs), sizes)  # [N]
    bad_room = (a["room"] < -1) | (a["room"] >= sizes[node_graph])
    if bad_room.any():
        g = int(node_graph[np.flatnonzero(bad_room)[0]])
        problems.append(f"{s} graph {g} ({a['scene_id'][g]}): room index out of range")
    if problems:
        return []
    node_ids = a["node_ids"].tolist()
    room_types = a["room_type"].tolist()
    graphs: list[EncodedGraph] = []
    for g in range(n_graphs):
        lo, hi = int(node_ptr[g]), int(node_ptr[g + 1])
        elo, ehi = int(edge_ptr[g]), int(edge_ptr[g + 1])
        has_targets, has_room_type, has_label, has_room_truth = (bool(f) for f in a["flags"][g])
        extra = a["room_label_extra"][lo:hi]  # [n, MAX_TYPES_PER_ROOM - 1]; all -1: None
        graphs.append(
            EncodedGraph(
                node_ids=node_ids[lo:hi],
                labels=a["labels"][lo:hi],
                edge_index=a["edge_index"][:, elo:ehi],
                category=a["category"][lo:hi],
                room=a["room"][lo:hi],
                target=a["target"][lo:hi] if has_targets else None,
                has_target=a["has_target"][lo:hi] if has_targets else None,
                warnings=list(warnings[g]) if g < len(warnings) else [],
                scene_id=str(a["scene_id"][g]),
                room_type=room_types[lo:hi] if has_room_type else None,
                room_label=a["room_label"][lo:hi] if has_label else None,
                room_label_extra=extra if has_label and bool((extra >= 0).any()) else None,
                room_target=a["room_target"][lo:hi] if has_room_truth else None,
                has_room_target=a["has_room_target"][lo:hi] if has_room_truth else None,
            )
        )
    return graphs
