"""The HM3D ground-truth dataset: per-scene graphs, scene splits and augmentation."""

from __future__ import annotations

import hashlib
import json
import math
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
from model.files import file_sha256
from model.graph.scene_graph import Edge, Layer, Node, Relation, SceneGraph, SceneGraphError
from model.paths import hm3d_metadata, hm3d_zip
from model.taxonomy.raw_mapping import LabelSource, RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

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
        missing = sorted(names - set(data) - {"skipped_scenes"})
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
    """One ground-truth SceneGraph per scene, in first-seen order."""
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
    """Scenes per split (train, val, test; sorted) and the skipped scenes. Seeded: the
    first round(val_fraction · n) shuffled HM3D train scenes validate; HM3D val scenes test."""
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
    Raises DatasetError naming what is missing."""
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
    """Build the dataset from the HM3DSem zip and metadata.csv under `data_root`."""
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
    provenance: Mapping[str, Any],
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
        instances=dict(instances),
        skipped_scenes=list(skipped_scenes),
        **asdict(config),
        **provenance,
    )
