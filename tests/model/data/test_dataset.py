"""HM3D dataset builder: ground-truth graphs, splits, augmentation in the train split, the cache."""

from __future__ import annotations

import csv
import io
import json
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from model.data.dataset import (
    DatasetConfig,
    DatasetError,
    HM3DDataset,
    build_dataset,
    build_ground_truth_graphs,
    encode_ground_truth,
    split_scenes,
)
from model.data.dataset_cache import FORMAT_VERSION, load_dataset, save_dataset
from model.data.encoding import EncodedGraph
from model.data.hm3d import Instance, Region, read_regions, read_splits
from model.files import file_sha256
from model.graph.scene_graph import Layer, Relation
from model.paths import data_dir, hm3d_metadata, hm3d_zip
from model.taxonomy.raw_mapping import RawMapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy, parse_taxonomy

MAPPING_TSV = """raw_name\tclass\taffordances\tnote
office chair\tchair\tdragged\t
dining chair\tchair\tcarried\t
chair\tchair\t\tplain chair: no sub-category
towel\tfabric\twet_surface\t
rug\tfabric\tfloor\t
trashcan\tcontainer_solids\tgarbage\t
mug\tcontainer_liquids\thot_liquids\t
table\ttable\t\t
wall\tdrop\t\t
floor\tdrop\t\t
"""

# scene → region → instances; room-type votes per region. 6 HM3D-train scenes, 2 HM3D-val
# scenes and one scene absent from metadata.csv.
TRAIN_SCENES = [f"0000{i}-train{i}" for i in range(6)]
VAL_SCENES = ["00800-valA", "00801-valB"]
ORPHAN_SCENE = "00999-orphan"
REGIONS = {
    0: "office chair_1:mug_2:wall_3:floor_4:table_5:sculpture_6",
    1: "dining chair_7:towel_8:rug_9:trashcan_10:chair_11:wall_12",
}
VOTES = {0: " Office", 1: " Bathroom"}


def write_fixture(root: Path) -> Path:
    """A data root with hm3dsem/HM3DSem-v0.2.zip (plus __MACOSX junk) and metadata.csv."""
    d = root / "hm3dsem"
    d.mkdir(parents=True)
    nb, votes = io.StringIO(), io.StringIO()
    nbw, vw = csv.writer(nb), csv.writer(votes)
    nbw.writerow(
        [
            "Scene Name",
            "Region #",
            "# Unique Categories",
            "# Objects",
            "Object Instances in Region",
            "Category",
        ]
    )
    vw.writerow(["Scene Name", "Region #", "Bathroom", "Office", "Weighted Room Proposal"])
    for scene in [*TRAIN_SCENES, *VAL_SCENES, ORPHAN_SCENE]:
        for region, instances in REGIONS.items():
            n = instances.count(":") + 1
            nbw.writerow([scene, region, n, n, instances, ""])
            vw.writerow([scene, region, 1, 2, VOTES[region]])
    with zipfile.ZipFile(d / "HM3DSem-v0.2.zip", "w") as zf:
        # Resource-fork junk with the same base name comes first, as in the real zip.
        zf.writestr("__MACOSX/._Per_Scene_Region_Neighborhoods.csv", b"\x00\x05\x16\x07junk")
        zf.writestr("Per_Scene_Region_Neighborhoods.csv", nb.getvalue())
        zf.writestr("Per_Scene_Region_Weighted_Votes.csv", votes.getvalue())
    with open(d / "metadata.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scene", "split", "furnished"])
        w.writerows([s, "train", "TRUE"] for s in TRAIN_SCENES)
        w.writerows([s, "val", "TRUE"] for s in VAL_SCENES)
    return root


@pytest.fixture(scope="module")
def data_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fixture(tmp_path_factory.mktemp("hm3d"))


@pytest.fixture(scope="module")
def dataset(data_root: Path, taxonomy: Taxonomy, mapping: RawMapping) -> HM3DDataset:
    return build_dataset(
        data_root,
        DatasetConfig(augmentations=3, heavy_augmentations=0),
        taxonomy=taxonomy,
        mapping=mapping,
    )


def region(scene: str, number: int, raw: list[tuple[str, str]], room_type: str) -> Region:
    return Region(scene, number, tuple(Instance(n, i) for n, i in raw), room_type)


def assert_same_graph(a: EncodedGraph, b: EncodedGraph) -> None:
    assert a.node_ids == b.node_ids
    assert a.scene_id == b.scene_id and a.room_type == b.room_type and a.warnings == b.warnings
    names = ("labels", "edge_index", "category", "room", "target", "has_target", "room_label")
    for name in (*names, "room_label_extra", "room_target", "has_room_target"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            assert x.dtype == y.dtype and x.shape == y.shape and np.array_equal(x, y), name


# ---------------------------------------------------------------------- ground truth
def test_ground_truth_graph_has_building_rooms_and_mapped_objects(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    regions = [
        region("s", 0, [("office chair", "1"), ("mug", "2")], "Office"),
        region("s", 1, [("towel", "3")], "Bathroom"),
    ]
    g = build_ground_truth_graphs(regions, mapping, taxonomy)["s"]
    assert [n.id for n in g.nodes] == ["building", "room_0", "obj_1", "obj_2", "room_1", "obj_3"]
    assert {(n.id, n.label, n.raw_label) for n in g.nodes_in(Layer.OBJECT)} == {
        ("obj_1", "chair", "office chair"),
        ("obj_2", "container_liquids", "mug"),
        ("obj_3", "fabric", "towel"),
    }
    # rooms are labelled with their HM3D vote, which the encoder reads as the room type
    assert [n.label for n in g.nodes_in(Layer.ROOM)] == ["Office", "Bathroom"]
    assert {(e.source, e.target) for e in g.edges} == {
        ("building", "room_0"),
        ("building", "room_1"),
        ("room_0", "obj_1"),
        ("room_0", "obj_2"),
        ("room_1", "obj_3"),
    }
    assert all(e.relation is Relation.CONTAINS for e in g.edges)
    assert all(n.position is None for n in g.nodes)
    assert g.node("room_1").metadata == {"hm3d_room_type": "Bathroom"}


def test_dropped_and_unknown_names_are_skipped_and_counted(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    raw = [("wall", "1"), ("floor", "2"), ("sculpture", "3"), ("chair", "4"), ("Table", "5")]
    g = build_ground_truth_graphs([region("s", 0, raw, "")], mapping, taxonomy)["s"]
    assert [n.id for n in g.nodes_in(Layer.OBJECT)] == ["obj_4", "obj_5"]
    assert g.metadata == {
        "scene": "s",
        "instances": 5,
        "mapped": 2,
        "dropped": 2,
        "unknown": 1,
    }


def test_duplicate_instance_ids_in_a_scene_raise_once_listing_each(
    taxonomy: Taxonomy, mapping: RawMapping
) -> None:
    regions = [
        region("s", 0, [("mug", "1"), ("towel", "2")], ""),
        region("s", 1, [("rug", "1"), ("trashcan", "2")], ""),
    ]
    with pytest.raises(DatasetError, match="2 problem") as info:
        build_ground_truth_graphs(regions, mapping, taxonomy)
    assert "'1'" in str(info.value) and "'2'" in str(info.value)


def test_mapping_of_another_taxonomy_is_rejected(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    other = parse_taxonomy(
        {"classes": ["chair"], "structural_labels": ["room", "building"], "categories": {}}
    )
    with pytest.raises(DatasetError, match="different taxonomy"):
        build_ground_truth_graphs([region("s", 0, [], "")], mapping, other)


def test_room_type_is_metadata_never_model_input(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    raw = [("office chair", "1"), ("mug", "2")]
    a = build_ground_truth_graphs([region("s", 0, raw, "Office")], mapping, taxonomy)["s"]
    b = build_ground_truth_graphs([region("s", 0, raw, "Kitchen")], mapping, taxonomy)["s"]
    ea, eb = (encode_ground_truth(g, "s", taxonomy, mapping) for g in (a, b))
    for name in ("labels", "edge_index", "category", "room", "target", "has_target"):
        assert np.array_equal(getattr(ea, name), getattr(eb, name)), name
    assert ea.room_type == ["", "Office", "", ""]
    assert eb.room_type == ["", "Kitchen", "", ""]


def test_ground_truth_targets_follow_sub_category(taxonomy: Taxonomy, mapping: RawMapping) -> None:
    raw = [("office chair", "1"), ("chair", "2"), ("mug", "3")]
    g = build_ground_truth_graphs([region("s", 0, raw, "")], mapping, taxonomy)["s"]
    enc = encode_ground_truth(g, "s", taxonomy, mapping)
    assert enc.target is not None and enc.has_target is not None
    rows = {nid: i for i, nid in enumerate(enc.node_ids)}
    chair = taxonomy.output_slices["chair"]
    assert enc.has_target.tolist() == [False, False, True, False, True]
    assert enc.target[rows["obj_1"], chair].tolist() == [1.0, 0.0, 0.0]  # dragged


# ---------------------------------------------------------------------- splits
@pytest.mark.parametrize(
    ("n", "fraction", "n_val"), [(10, 0.1, 1), (145, 0.1, 15), (5, 0.1, 1), (1, 0.1, 0), (8, 0, 0)]
)
def test_split_scenes_sizes(n: int, fraction: float, n_val: int) -> None:
    scenes = [f"t{i:03d}" for i in range(n)]
    splits, skipped = split_scenes(dict.fromkeys(scenes, "train"), scenes, fraction, seed=0)
    assert (len(splits["train"]), len(splits["val"]), splits["test"], skipped) == (
        n - n_val,
        n_val,
        [],
        [],
    )


def test_split_scenes_is_seeded() -> None:
    scenes = [f"t{i:03d}" for i in range(40)]
    official = dict.fromkeys(scenes, "train")
    a, _ = split_scenes(official, scenes, 0.25, seed=0)
    b, _ = split_scenes(official, scenes, 0.25, seed=0)
    c, _ = split_scenes(official, scenes, 0.25, seed=1)
    assert a == b and a["val"] != c["val"]


def test_splits_are_disjoint_and_test_is_hm3d_val(dataset: HM3DDataset) -> None:
    scenes = {s: {g.scene_id for g in dataset.split(s)} for s in ("train", "val", "test")}
    assert scenes["test"] == set(VAL_SCENES)
    assert scenes["train"] | scenes["val"] == set(TRAIN_SCENES)
    assert not scenes["train"] & scenes["val"]
    assert len(scenes["val"]) == 1  # round(0.1 · 6) = 1
    assert dataset.summary.scenes == {"train": 5, "val": 1, "test": 2}


def test_scene_missing_from_metadata_is_skipped_and_listed(dataset: HM3DDataset) -> None:
    assert dataset.summary.skipped_scenes == [ORPHAN_SCENE]
    assert all(
        g.scene_id != ORPHAN_SCENE for s in ("train", "val", "test") for g in dataset.split(s)
    )


def test_train_holds_ground_truth_then_k_copies_val_and_test_are_complete(
    dataset: HM3DDataset,
) -> None:
    assert len(dataset.train) == 5 * (1 + 3)
    for i in range(0, len(dataset.train), 4):
        full, copies = dataset.train[i], dataset.train[i + 1 : i + 4]
        assert {c.scene_id for c in copies} == {full.scene_id}
        for c in copies:  # 11 nodes → round(2.2) = 2 objects deleted
            assert full.num_nodes - c.num_nodes == 2
            assert set(c.node_ids) < set(full.node_ids)
    # 1 building + 2 rooms + 8 mapped objects (walls, floors and the sculpture are skipped)
    assert all(g.num_nodes == 11 for g in [*dataset.val, *dataset.test])


def test_summary_counts_nodes_and_labelled_nodes_per_category(dataset: HM3DDataset) -> None:
    s = dataset.summary
    assert s.graphs == {"train": 20, "val": 1, "test": 2}
    assert s.nodes["test"] == 22 and s.object_nodes["test"] == 16
    # per graph: chairs office/dining/plain, 1 mug, towel + rug, 1 trashcan; plain chair no gt
    assert s.labelled_nodes["test"] == {
        "chair": 4,
        "fabric": 4,
        "container_solids": 2,
        "container_liquids": 2,
    }
    assert s.category_nodes["test"]["chair"] == 6
    assert s.nodes["train"] == sum(g.num_nodes for g in dataset.train)
    assert s.instances == {"total": 8 * 12, "mapped": 8 * 8, "dropped": 8 * 3, "unknown": 8}
    json.dumps(s.to_dict())  # JSON-serializable


def test_summary_records_config_and_source_hashes(data_root: Path, dataset: HM3DDataset) -> None:
    s = dataset.summary
    assert (s.augmentations, s.drop_fraction, s.val_fraction, s.seed) == (3, 0.2, 0.1, 0)
    assert s.source_sha256 == file_sha256(hm3d_zip(data_root))
    assert s.metadata_sha256 == file_sha256(hm3d_metadata(data_root))


def test_build_accepts_hm3dsem_folder_or_zip(
    data_root: Path, taxonomy: Taxonomy, mapping: RawMapping, dataset: HM3DDataset
) -> None:
    for where in (data_root / "hm3dsem", hm3d_zip(data_root)):
        ds = build_dataset(
            where, DatasetConfig(3, heavy_augmentations=0), taxonomy=taxonomy, mapping=mapping
        )
        assert ds.summary == dataset.summary


def test_build_is_deterministic_for_a_seed(
    data_root: Path, taxonomy: Taxonomy, mapping: RawMapping, dataset: HM3DDataset
) -> None:
    again = build_dataset(
        data_root, DatasetConfig(3, heavy_augmentations=0), taxonomy=taxonomy, mapping=mapping
    )
    for a, b in zip(dataset.train, again.train, strict=True):
        assert_same_graph(a, b)
    other = build_dataset(
        data_root,
        DatasetConfig(3, seed=5, heavy_augmentations=0),
        taxonomy=taxonomy,
        mapping=mapping,
    )

    def copies(ds: HM3DDataset) -> dict[str, list[list[str]]]:
        out: dict[str, list[list[str]]] = {}
        for g in ds.train:
            out.setdefault(g.scene_id, []).append(g.node_ids)
        return out

    mine, theirs = copies(dataset), copies(other)
    common = sorted(set(mine) & set(theirs))
    assert common  # 5 of 6 scenes are train under either seed
    assert all(mine[s][0] == theirs[s][0] for s in common)  # complete graphs agree
    assert any(mine[s][1:] != theirs[s][1:] for s in common)  # deletions differ


def test_missing_data_names_the_paths(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match=r"HM3DSem-v0\.2\.zip"):
        build_dataset(tmp_path, DatasetConfig())


@pytest.mark.parametrize(
    "kwargs",
    [{"augmentations": -1}, {"drop_fraction": 1.5}, {"val_fraction": 1.0}, {"seed": -3}],
)
def test_config_rejects_out_of_range(kwargs: dict[str, float]) -> None:
    with pytest.raises(DatasetError, match=next(iter(kwargs))):
        DatasetConfig(**kwargs)  # type: ignore[arg-type]


# ---------------------------------------------------------------------- cache
def test_save_load_round_trip_is_equal(dataset: HM3DDataset, tmp_path: Path) -> None:
    path = tmp_path / "ds.npz"
    save_dataset(dataset, path)
    back = load_dataset(path, taxonomy=load_taxonomy())
    assert back.summary == dataset.summary
    for split in ("train", "val", "test"):
        assert len(back.split(split)) == len(dataset.split(split))
        for a, b in zip(dataset.split(split), back.split(split), strict=True):
            assert_same_graph(a, b)


def test_round_trip_keeps_graphs_without_targets_or_room_types(
    dataset: HM3DDataset, tmp_path: Path
) -> None:
    g = dataset.test[0]
    bare = EncodedGraph(g.node_ids, g.labels, g.edge_index, g.category, g.room, scene_id="x")
    assert g.room_label is not None
    tie = replace(g, room_label_extra=np.full((g.num_nodes, 3), -1, np.int64))
    first_room = int(np.flatnonzero(g.room_label >= 0)[0])
    tie.room_label_extra[first_room, :2] = [4, 7]  # a composite of three types
    summary = replace(dataset.summary, graphs={"train": 0, "val": 0, "test": 3})
    ds = HM3DDataset([], [], [bare, g, tie], summary)
    save_dataset(ds, tmp_path / "bare.npz")
    back = load_dataset(tmp_path / "bare.npz")
    assert_same_graph(back.test[0], bare)
    assert_same_graph(back.test[1], g)
    assert_same_graph(back.test[2], tie)


def _rewrite(path: Path, out: Path, change: dict[str, np.ndarray | None]) -> None:
    with np.load(path) as npz:
        arrays = {k: npz[k] for k in npz.files}
    for k, v in change.items():
        if v is None:
            del arrays[k]
        else:
            arrays[k] = v
    np.savez_compressed(out, **arrays)  # type: ignore[arg-type]


def _header(path: Path, **changes: object) -> np.ndarray:
    with np.load(path) as npz:
        h = json.loads(str(npz["header"]))
    h.update(changes)
    return np.asarray(json.dumps(h))


@pytest.mark.parametrize(
    ("corruption", "message"),
    [
        ("garbage", "not a readable"),
        ("truncated", "not a readable"),
        ("no_header", "no 'header'"),
        ("wrong_format", "format 'something-else'"),
        ("old_version", f"format version {FORMAT_VERSION - 1}"),
        ("missing_array", r"missing arrays \['val.labels'\]"),
        ("edge_out_of_range", "edge_index out of range"),
        ("short_category", "test.category has"),
        ("bad_ptr", "test.node_ptr is not a valid offset"),
    ],
)
def test_corrupt_cache_raises_dataset_error(
    dataset: HM3DDataset, tmp_path: Path, corruption: str, message: str
) -> None:
    good, bad = tmp_path / "good.npz", tmp_path / "bad.npz"
    save_dataset(dataset, good)
    if corruption == "garbage":
        bad.write_bytes(b"definitely not an npz")
    elif corruption == "truncated":
        bad.write_bytes(good.read_bytes()[:200])
    elif corruption == "no_header":
        _rewrite(good, bad, {"header": None})
    elif corruption == "wrong_format":
        _rewrite(good, bad, {"header": _header(good, format="something-else")})
    elif corruption == "old_version":
        _rewrite(good, bad, {"header": _header(good, version=FORMAT_VERSION - 1)})
    elif corruption == "missing_array":
        _rewrite(good, bad, {"val.labels": None})
    elif corruption == "edge_out_of_range":
        edges = np.load(good)["test.edge_index"].copy()
        edges[1, 0] = 999
        _rewrite(good, bad, {"test.edge_index": edges})
    elif corruption == "short_category":
        _rewrite(good, bad, {"test.category": np.load(good)["test.category"][:-1]})
    elif corruption == "bad_ptr":
        ptr = np.load(good)["test.node_ptr"].copy()
        ptr[-1] += 1
        _rewrite(good, bad, {"test.node_ptr": ptr})
    with pytest.raises(DatasetError, match=message):
        load_dataset(bad)


def test_cache_of_another_taxonomy_is_rejected(dataset: HM3DDataset, tmp_path: Path) -> None:
    save_dataset(dataset, tmp_path / "ds.npz")
    other = parse_taxonomy(
        {"classes": ["chair"], "structural_labels": ["room", "building"], "categories": {}}
    )
    with pytest.raises(DatasetError, match="taxonomy"):
        load_dataset(tmp_path / "ds.npz", taxonomy=other)


def test_missing_cache_says_how_to_build(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="ceci dataset build"):
        load_dataset(tmp_path / "nope.npz")


def test_cache_loads_without_pickle(dataset: HM3DDataset, tmp_path: Path) -> None:
    save_dataset(dataset, tmp_path / "ds.npz")
    with np.load(tmp_path / "ds.npz", allow_pickle=False) as npz:
        assert all(npz[k].dtype != object for k in npz.files)


# ---------------------------------------------------------------------- real data
def test_real_hm3d_build_splits_by_official_metadata() -> None:
    root = data_dir()
    if root is None or not hm3d_zip(root).is_file() or not hm3d_metadata(root).is_file():
        pytest.skip("HM3DSem data not available (set CECI_DATA_DIR or provide ../shared/data)")
    ds = build_dataset(root, DatasetConfig(augmentations=1, heavy_augmentations=0))
    official = read_splits(hm3d_metadata(root))
    regions = read_regions(hm3d_zip(root))
    assert {g.scene_id for g in ds.test} == {
        r.scene for r in regions if official.get(r.scene) == "val"
    }
    pool = {r.scene for r in regions if official.get(r.scene) == "train"}
    train, val = {g.scene_id for g in ds.train}, {g.scene_id for g in ds.val}
    assert train | val == pool and not train & val
    assert ds.summary.instances["total"] == sum(len(r.instances) for r in regions)
    assert ds.summary.source_sha256 == file_sha256(hm3d_zip(root))
    assert len(ds.train) == 2 * len(train)
