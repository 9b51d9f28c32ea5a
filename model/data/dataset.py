"""The HM3D ground-truth dataset: per-scene graphs, scene splits, augmentation and the cache file.

Ground truth (paper, "Dataset Generation and Data Augmentation"): one graph per HM3D scene with a
`building` node, one `room_<region>` node per region and one `obj_<instance id>` node per
instance whose raw name resolves to a class; `contains` edges run building → room → object.
With `DatasetConfig.keep_unresolved`, instances whose raw name the mapping drops (walls,
vents...) are kept too, labelled with that name, so that they encode as `unknown` input nodes.
The statistics carry no positions, so none are set. Each room is labelled with HM3D's weighted
room-type vote (`room` when there is none), which the encoder reads as the room type when the
room-type taxonomy knows it (a tie, "Tie: Bedroom & Office", as the composite of its types); the
vote is also kept as `metadata["hm3d_room_type"]` (and
`EncodedGraph.room_type`) for the room-type reference baseline.

Splits, by scene: HM3D `train` scenes are split (seeded) into train and validation by
`val_fraction`; HM3D `val` scenes form the held-out test set. Scenes absent from metadata.csv,
or with any other split, are skipped and listed in `DatasetSummary.skipped_scenes`.

The train split holds, per scene, the complete graph followed by its `augmentations` incomplete
copies (the paper's deletion) and its `heavy_augmentations` heavily incomplete ones
(`model.data.augment`). Validation and test hold complete graphs only.

The cache is one compressed `.npz` of plain arrays plus a JSON header (no pickle).
"""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from model.data.augment import augment_graph, heavy_augment_graph
from model.data.encoding import EncodedGraph, encode_graph
from model.data.hm3d import HM3DFormatError, Region, read_regions, read_splits
from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph, SceneGraphError
from model.paths import hm3d_metadata, hm3d_zip
from model.taxonomy.raw_mapping import LabelSource, RawMapping, load_raw_mapping
from model.taxonomy.room_types import MAX_TYPES_PER_ROOM
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

FORMAT_NAME = "ceci-hm3d-dataset"
FORMAT_VERSION = 3  # 2: room labels and room-level truth; 3: composite room types
SPLITS: tuple[str, ...] = ("train", "val", "test")
BUILDING_ID = "building"
ROOM_TYPE_KEY = "hm3d_room_type"
# Official HM3D split of a scene → the split it feeds here ("train" is divided into train/val).
HM3D_TRAIN, HM3D_VAL = "train", "val"
# Per-scene instance counts kept in each ground-truth graph's metadata.
_INSTANCE_KEYS = ("instances", "mapped", "dropped", "unknown")


class DatasetError(ValueError):
    """The data, the configuration or a cache file is unusable; the message says what and where."""


@dataclass(frozen=True)
class DatasetConfig:
    """How to build the dataset."""

    augmentations: int = 10  # K: incomplete copies per train graph
    drop_fraction: float = 0.2  # objects deleted per copy, as a fraction of all nodes
    val_fraction: float = 0.1  # share of HM3D train scenes held out for validation
    seed: int = 0  # seeds the train/val split and every augmentation
    heavy_augmentations: int = 9  # heavily incomplete copies per train graph (augment.HEAVY_MODES)
    keep_unresolved: bool = False  # keep dropped raw names as `unknown` object nodes

    def __post_init__(self) -> None:
        problems = []
        if self.augmentations < 0:
            problems.append(f"augmentations={self.augmentations} must be >= 0")
        if self.heavy_augmentations < 0:
            problems.append(f"heavy_augmentations={self.heavy_augmentations} must be >= 0")
        if not 0.0 <= self.drop_fraction <= 1.0:
            problems.append(f"drop_fraction={self.drop_fraction} must be within [0, 1]")
        if not 0.0 <= self.val_fraction < 1.0:
            problems.append(f"val_fraction={self.val_fraction} must be within [0, 1)")
        if self.seed < 0:
            problems.append(f"seed={self.seed} must be >= 0")
        if problems:
            raise DatasetError("invalid DatasetConfig: " + "; ".join(problems))


_OPTIONAL_SUMMARY_KEYS = ("heavy_augmentations", "keep_unresolved")  # absent before format 2


@dataclass
class DatasetSummary:
    """Counts and provenance of a built dataset. Per-split dicts are keyed train/val/test."""

    graphs: dict[str, int]
    nodes: dict[str, int]
    object_nodes: dict[str, int]
    category_nodes: dict[str, dict[str, int]]  # split → category → object nodes in it
    labelled_nodes: dict[str, dict[str, int]]  # split → category → nodes with ground truth
    scenes: dict[str, int]
    augmentations: int  # K
    drop_fraction: float
    val_fraction: float
    seed: int
    source_sha256: str  # of HM3DSem-v0.2.zip
    metadata_sha256: str  # of metadata.csv
    taxonomy_sha256: str
    raw_mapping_sha256: str
    # HM3D instances over all scenes used: total, mapped (kept), dropped, unknown (both skipped)
    instances: dict[str, int]
    skipped_scenes: list[str] = field(default_factory=list)  # no usable split in metadata.csv
    heavy_augmentations: int = 0
    keep_unresolved: bool = False

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serializable dict."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DatasetSummary:
        """Inverse of `to_dict`; DatasetError names missing or unexpected keys."""
        names = {f.name for f in fields(cls)}
        missing = sorted(names - set(data) - {"skipped_scenes", *_OPTIONAL_SUMMARY_KEYS})
        extra = sorted(set(data) - names)
        if missing or extra:
            raise DatasetError(f"dataset summary: missing keys {missing}, unexpected keys {extra}")
        return cls(**dict(data))


@dataclass
class HM3DDataset:
    """Encoded graphs per split and their summary."""

    train: list[EncodedGraph]  # per train scene: the complete graph, then K incomplete copies
    val: list[EncodedGraph]  # complete graphs of the validation scenes
    test: list[EncodedGraph]  # complete graphs of the HM3D `val` scenes (held out)
    summary: DatasetSummary

    def split(self, name: str) -> list[EncodedGraph]:
        """The graphs of split `name` (train, val or test)."""
        if name not in SPLITS:
            raise DatasetError(f"unknown split {name!r}; expected one of {list(SPLITS)}")
        graphs: list[EncodedGraph] = getattr(self, name)
        return graphs


# --------------------------------------------------------------------------- ground truth
def build_ground_truth_graphs(
    regions: list[Region],
    mapping: RawMapping,
    taxonomy: Taxonomy,
    keep_unresolved: bool = False,
) -> dict[str, SceneGraph]:
    """One ground-truth SceneGraph per scene, in first-seen order.

    Instances whose raw name is dropped by, or unknown to, the mapping are skipped (with
    `keep_unresolved`: kept as objects labelled with the raw name); each graph's `metadata`
    counts `instances`, `mapped`, `dropped` and `unknown`. Duplicate regions or instance ids
    within a scene are collected and raised once as a DatasetError.
    """
    if mapping.taxonomy.sha256 != taxonomy.sha256:
        raise DatasetError(
            "the raw mapping was parsed against a different taxonomy "
            f"({mapping.taxonomy.sha256[:12]}) than the one given ({taxonomy.sha256[:12]})"
        )
    by_scene: dict[str, list[Region]] = {}
    for r in regions:
        by_scene.setdefault(r.scene, []).append(r)
    problems: list[str] = []
    graphs: dict[str, SceneGraph] = {}
    for scene, scene_regions in by_scene.items():
        nodes = [Node(BUILDING_ID, Layer.BUILDING, "building")]
        edges: list[Edge] = []
        counts: Counter[str] = Counter()
        seen_regions: set[int] = set()
        seen_instances: dict[str, int] = {}
        for r in scene_regions:
            if r.region in seen_regions:
                problems.append(f"scene {scene!r}: region {r.region} appears twice")
                continue
            seen_regions.add(r.region)
            room_id = f"room_{r.region}"
            label = r.room_type or "room"
            nodes.append(Node(room_id, Layer.ROOM, label, metadata={ROOM_TYPE_KEY: r.room_type}))
            edges.append(Edge(BUILDING_ID, room_id, Relation.CONTAINS))
            for inst in r.instances:
                counts["instances"] += 1
                res = mapping.resolve(inst.raw_name)
                if res.cls is None:
                    counts["dropped" if res.source is LabelSource.DROPPED else "unknown"] += 1
                    if not keep_unresolved:
                        continue
                if inst.instance_id in seen_instances:
                    problems.append(
                        f"scene {scene!r}: instance id {inst.instance_id!r} appears in region "
                        f"{seen_instances[inst.instance_id]} and region {r.region}"
                    )
                    continue
                seen_instances[inst.instance_id] = r.region
                counts["mapped"] += res.cls is not None
                obj_id = f"obj_{inst.instance_id}"
                label = res.cls if res.cls is not None else inst.raw_name
                nodes.append(Node(obj_id, Layer.OBJECT, label, raw_label=inst.raw_name))
                edges.append(Edge(room_id, obj_id, Relation.CONTAINS))
        meta = {"scene": scene, **{k: counts[k] for k in _INSTANCE_KEYS}}
        try:
            graphs[scene] = SceneGraph(nodes, edges, metadata=meta)
        except SceneGraphError as exc:
            problems.append(f"scene {scene!r}: {exc}")
    if problems:
        raise DatasetError(
            f"HM3D ground truth: {len(problems)} problem(s): " + "; ".join(problems[:20])
        )
    return graphs


def encode_ground_truth(
    graph: SceneGraph, scene: str, taxonomy: Taxonomy, mapping: RawMapping
) -> EncodedGraph:
    """Encode a ground-truth graph with targets, its scene id and per-row room-type votes."""
    enc = encode_graph(graph, taxonomy, mapping, with_targets=True)
    enc.scene_id = scene
    enc.room_type = [
        str(graph.node(nid).metadata.get(ROOM_TYPE_KEY, ""))
        if graph.node(nid).layer is Layer.ROOM
        else ""
        for nid in enc.node_ids
    ]
    return enc


# --------------------------------------------------------------------------- splits
def split_scenes(
    splits: Mapping[str, str], scenes: Iterable[str], val_fraction: float, seed: int
) -> tuple[dict[str, list[str]], list[str]]:
    """Scenes per split (train, val, test; each sorted) and the skipped scenes (sorted).

    HM3D `train` scenes are shuffled by `seed` and the first `round(val_fraction · n)` (at least
    one when val_fraction > 0 and n >= 2) become validation; HM3D `val` scenes are the test set.
    """
    pool = sorted(s for s in scenes if splits.get(s) == HM3D_TRAIN)
    test = sorted(s for s in scenes if splits.get(s) == HM3D_VAL)
    skipped = sorted(s for s in scenes if splits.get(s) not in (HM3D_TRAIN, HM3D_VAL))
    n_val = math.floor(val_fraction * len(pool) + 0.5)
    if val_fraction > 0 and len(pool) >= 2:
        n_val = min(max(n_val, 1), len(pool) - 1)
    order = np.random.default_rng(seed).permutation(len(pool))
    val = sorted(pool[i] for i in order[:n_val])
    train = sorted(pool[i] for i in order[n_val:])
    return {"train": train, "val": val, "test": test}, skipped


# --------------------------------------------------------------------------- build
def resolve_hm3d_paths(path: Path) -> tuple[Path, Path]:
    """The HM3DSem zip and metadata.csv for `path`: a data root, its `hm3dsem/`, or the zip.

    Raises DatasetError naming what was looked for when either file is missing.
    """
    p = Path(path)
    if p.is_file():
        zip_path, meta_path = p, p.parent / "metadata.csv"
    elif (p / "hm3dsem").is_dir():
        zip_path, meta_path = hm3d_zip(p), hm3d_metadata(p)
    else:
        zip_path, meta_path = p / hm3d_zip(Path()).name, p / "metadata.csv"
    missing = [str(q) for q in (zip_path, meta_path) if not q.is_file()]
    if missing:
        raise DatasetError(
            f"HM3D data not found: missing {missing}. Pass --data with a data root holding "
            "hm3dsem/HM3DSem-v0.2.zip and hm3dsem/metadata.csv (or set CECI_DATA_DIR)"
        )
    return zip_path, meta_path


def file_sha256(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def raw_mapping_sha256(mapping: RawMapping) -> str:
    """SHA-256 of the mapping's content (normalized name, class, affordances), order-free."""
    canon = sorted((k, e.cls, list(e.affordances)) for k, e in mapping.entries.items())
    return hashlib.sha256(json.dumps(canon).encode()).hexdigest()


def build_dataset(
    data_root: Path,
    config: DatasetConfig,
    progress: bool = False,
    *,
    taxonomy: Taxonomy | None = None,
    mapping: RawMapping | None = None,
) -> HM3DDataset:
    """Build the dataset from the HM3DSem zip and metadata.csv under `data_root`.

    `data_root` may also be the `hm3dsem/` folder or the zip itself (see `resolve_hm3d_paths`).
    Taxonomy and mapping default to the packaged ones. With `progress`, a tqdm bar runs over
    scenes.
    """
    tax = taxonomy or load_taxonomy()
    raw = mapping or load_raw_mapping(taxonomy=tax)
    zip_path, meta_path = resolve_hm3d_paths(data_root)
    try:
        regions = read_regions(zip_path)
    except HM3DFormatError as exc:
        raise DatasetError(f"cannot read {zip_path}: {exc}") from exc
    try:
        official = read_splits(meta_path)
    except (OSError, KeyError, UnicodeDecodeError) as exc:
        raise DatasetError(
            f"cannot read splits from {meta_path}: {exc!r}; expected columns 'scene' and 'split'"
        ) from exc
    graphs = build_ground_truth_graphs(regions, raw, tax, config.keep_unresolved)
    scenes, skipped = split_scenes(official, graphs, config.val_fraction, config.seed)
    out: dict[str, list[EncodedGraph]] = {s: [] for s in SPLITS}
    instances: Counter[str] = Counter()
    todo = [(split, scene) for split in SPLITS for scene in scenes[split]]
    for split, scene in tqdm(todo, desc="HM3D scenes", unit="scene", disable=not progress):
        graph = graphs[scene]
        instances.update({k: int(graph.metadata[k]) for k in _INSTANCE_KEYS})
        enc = encode_ground_truth(graph, scene, tax, raw)
        out[split].append(enc)
        if split == "train":
            out[split].extend(
                augment_graph(enc, tax, config.augmentations, config.drop_fraction, config.seed)
            )
            out[split].extend(
                heavy_augment_graph(enc, tax, config.heavy_augmentations, config.seed)
            )
    summary = summarize(
        out,
        scenes={s: len(v) for s, v in scenes.items()},
        taxonomy=tax,
        config=config,
        provenance={
            "source_sha256": file_sha256(zip_path),
            "metadata_sha256": file_sha256(meta_path),
            "taxonomy_sha256": tax.sha256,
            "raw_mapping_sha256": raw_mapping_sha256(raw),
        },
        instances={
            "total": instances["instances"],
            **{k: instances[k] for k in ("mapped", "dropped", "unknown")},
        },
        skipped_scenes=skipped,
    )
    return HM3DDataset(out["train"], out["val"], out["test"], summary)


def summarize(
    graphs: Mapping[str, list[EncodedGraph]],
    *,
    scenes: dict[str, int],
    taxonomy: Taxonomy,
    config: DatasetConfig,
    provenance: Mapping[str, str],
    instances: dict[str, int],
    skipped_scenes: list[str],
) -> DatasetSummary:
    """Count graphs, nodes, object nodes and labelled nodes per category for each split."""
    cat_names = list(taxonomy.categories)
    index = taxonomy.label_index()
    structural = [index[s] for s in taxonomy.structural_labels]
    category_nodes: dict[str, dict[str, int]] = {}
    labelled: dict[str, dict[str, int]] = {}
    for split in SPLITS:
        cat_counts = np.zeros(len(cat_names), dtype=np.int64)
        lab_counts = np.zeros(len(cat_names), dtype=np.int64)
        for g in graphs[split]:
            in_cat = g.category >= 0
            cat_counts += np.bincount(g.category[in_cat], minlength=len(cat_names))
            if g.has_target is not None:
                lab = in_cat & g.has_target
                lab_counts += np.bincount(g.category[lab], minlength=len(cat_names))
        category_nodes[split] = dict(zip(cat_names, cat_counts.tolist(), strict=True))
        labelled[split] = dict(zip(cat_names, lab_counts.tolist(), strict=True))
    return DatasetSummary(
        graphs={s: len(graphs[s]) for s in SPLITS},
        nodes={s: sum(g.num_nodes for g in graphs[s]) for s in SPLITS},
        object_nodes={
            s: int(sum((~np.isin(g.labels, structural)).sum() for g in graphs[s])) for s in SPLITS
        },
        category_nodes=category_nodes,
        labelled_nodes=labelled,
        scenes=dict(scenes),
        augmentations=config.augmentations,
        drop_fraction=config.drop_fraction,
        val_fraction=config.val_fraction,
        seed=config.seed,
        source_sha256=provenance["source_sha256"],
        metadata_sha256=provenance["metadata_sha256"],
        taxonomy_sha256=provenance["taxonomy_sha256"],
        raw_mapping_sha256=provenance["raw_mapping_sha256"],
        instances=dict(instances),
        skipped_scenes=list(skipped_scenes),
        heavy_augmentations=config.heavy_augmentations,
        keep_unresolved=config.keep_unresolved,
    )


# --------------------------------------------------------------------------- cache file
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

    targets = [
        g.target if g.target is not None else np.zeros((g.num_nodes, width), np.float32)
        for g in graphs
    ]
    has = [
        g.has_target if g.has_target is not None else np.zeros(g.num_nodes, bool) for g in graphs
    ]
    room_types = [t for g in graphs for t in (g.room_type or [""] * g.num_nodes)]
    room_labels = [
        g.room_label if g.room_label is not None else np.full(g.num_nodes, -1, np.int64)
        for g in graphs
    ]
    extra_width = MAX_TYPES_PER_ROOM - 1
    room_extra = [
        g.room_label_extra
        if g.room_label_extra is not None
        else np.full((g.num_nodes, extra_width), -1, np.int64)
        for g in graphs
    ]
    room_targets = [
        g.room_target if g.room_target is not None else np.zeros((g.num_nodes, width), np.float32)
        for g in graphs
    ]
    has_room = [
        g.has_room_target if g.has_room_target is not None else np.zeros(g.num_nodes, bool)
        for g in graphs
    ]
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
        "has_room_target": cat(has_room, np.bool_, (0,)),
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
    """Read a cache written by `save_dataset`, validating format, version and array shapes.

    With `taxonomy`, its hash must match the one the dataset was built with. Every problem
    found is raised once as a DatasetError.
    """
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
    for k in ("target", "room_target"):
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
