"""The shipped default checkpoint: loads, matches the taxonomy, and shows room context."""

from __future__ import annotations

import pytest

from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.checkpoint import file_sha256, load_checkpoint
from model.nn.predictor import DEFAULT_CHECKPOINT, Predictor
from model.paths import data_dir
from model.taxonomy.taxonomy import load_taxonomy

MAX_BYTES = 5 * 1024 * 1024


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint()


def _building(rooms: dict[str, list[str]]) -> SceneGraph:
    """One building; each room holds the listed classes (ids `<room>_<i>`)."""
    nodes = [Node("b", Layer.BUILDING, "building")]
    edges = []
    for room, classes in rooms.items():
        nodes.append(Node(room, Layer.ROOM, "room"))
        edges.append(Edge("b", room))
        for i, cls in enumerate(classes):
            nodes.append(Node(f"{room}_{i}", Layer.OBJECT, cls))
            edges.append(Edge(room, f"{room}_{i}"))
    return SceneGraph(nodes, edges)


def test_shipped_checkpoint_is_small_and_matches_the_taxonomy() -> None:
    assert DEFAULT_CHECKPOINT.stat().st_size < MAX_BYTES
    tax = load_taxonomy()
    ckpt = load_checkpoint(DEFAULT_CHECKPOINT, tax)
    assert ckpt.taxonomy_sha256 == tax.sha256
    assert ckpt.config.layers == 9


def test_model_info_names_the_shipped_file(predictor: Predictor) -> None:
    assert predictor.info.sha256 == file_sha256(DEFAULT_CHECKPOINT)
    assert predictor.info.name and predictor.info.version


def test_chair_near_a_desk_is_dragged_more_than_a_kitchen_chair(predictor: Predictor) -> None:
    g = _building(
        {
            "office": ["desk", "monitor", "computer", "chair"],
            "kitchen": ["refrigerator", "stove", "kitchen_counter", "chair"],
        }
    )
    pred = predictor.predict(g).affordances
    assert pred["office_3"]["dragged"] > pred["kitchen_3"]["dragged"] + 0.05


def test_bathroom_fabric_is_for_wet_surfaces_more_than_living_room_fabric(
    predictor: Predictor,
) -> None:
    g = _building(
        {
            "bath": ["toilet", "sink", "bathtub", "fabric"],
            "living": ["sofa", "tv", "coffee_table", "fabric"],
        }
    )
    pred = predictor.predict(g).affordances
    assert pred["bath_3"]["wet_surface"] > pred["living_3"]["wet_surface"] + 0.05


@pytest.mark.parametrize(
    "classes", [["chair"], ["fabric", "container_solids", "container_liquids", "bed", "chair"]]
)
def test_probabilities_sum_to_one(predictor: Predictor, classes: list[str]) -> None:
    pred = predictor.predict(_building({"r": classes}))
    assert len(pred.affordances) == sum(c != "bed" for c in classes)
    for dist in pred.affordances.values():
        assert sum(dist.values()) == pytest.approx(1.0, abs=1e-6)


def test_shipped_model_beats_the_class_prior_on_real_validation_scenes(
    predictor: Predictor,
) -> None:
    root = data_dir()
    if root is None or not (root / "hm3dsem" / "HM3DSem-v0.2.zip").is_file():
        pytest.skip("HM3D data not available (set CECI_DATA_DIR or place ../shared/data)")
    from model.data.dataset import DatasetConfig, build_dataset
    from model.training.baselines import ClassPrior
    from model.training.evaluate import PredictorEstimator, evaluate_estimator

    ds = build_dataset(root, DatasetConfig(augmentations=0))
    tax = predictor.taxonomy
    prior = evaluate_estimator(ClassPrior.fit(ds.train, tax), ds.val, tax)
    ceci = evaluate_estimator(PredictorEstimator(predictor), ds.val, tax)
    key = "wasserstein_indexed_category_mean"
    assert ceci[key] < prior[key]
