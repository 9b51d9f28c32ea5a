"""The shipped default checkpoint (v2): loads, carries its taxonomy, shows room context, room
types and room-level expectation, and keeps serving when the taxonomy grows; the previous
shipped model (v1) still loads."""

from __future__ import annotations

from pathlib import Path

import pytest

import model.taxonomy.taxonomy as taxonomy_module
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.checkpoint import file_sha256, load_checkpoint
from model.nn.predictor import DEFAULT_CHECKPOINT, Predictor
from model.paths import V1_CHECKPOINT, data_dir
from model.taxonomy.taxonomy import load_taxonomy

MAX_BYTES = 5 * 1024 * 1024


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint()


def _building(rooms: dict[str, list[str]], labels: dict[str, str] | None = None) -> SceneGraph:
    """One building; each room holds the listed classes (ids `<room>_<i>`), labelled `room` or
    as `labels` says."""
    nodes = [Node("b", Layer.BUILDING, "building")]
    edges = []
    for room, classes in rooms.items():
        nodes.append(Node(room, Layer.ROOM, (labels or {}).get(room, "room")))
        edges.append(Edge("b", room))
        for i, cls in enumerate(classes):
            nodes.append(Node(f"{room}_{i}", Layer.OBJECT, cls))
            edges.append(Edge(room, f"{room}_{i}"))
    return SceneGraph(nodes, edges)


def test_shipped_checkpoint_is_small_and_carries_the_taxonomy() -> None:
    assert DEFAULT_CHECKPOINT.stat().st_size < MAX_BYTES
    tax = load_taxonomy()
    ckpt = load_checkpoint(DEFAULT_CHECKPOINT, tax)
    assert ckpt.taxonomy_sha256 == tax.sha256 and ckpt.notes == []
    assert DEFAULT_CHECKPOINT.name == f"ceci_{ckpt.version}.pt"  # named by release
    assert ckpt.is_context and ckpt.version == "3.0" and ckpt.config.evidence  # type: ignore[union-attr]
    assert ckpt.calibration and set(ckpt.calibration) == {"success", "room"}


def test_the_previous_shipped_model_still_loads_and_answers() -> None:
    tax = load_taxonomy()
    ckpt = load_checkpoint(V1_CHECKPOINT, tax)
    assert ckpt.architecture == "gcn" and ckpt.config.layers == 9  # type: ignore[union-attr]
    assert V1_CHECKPOINT.name == f"ceci_{ckpt.version}.pt"
    v1 = Predictor.from_checkpoint(V1_CHECKPOINT)
    pred = v1.predict(_building({"r": ["chair", "chair", "desk"]}))
    assert pred.success == pred.affordances and set(pred.rooms) == {"r"}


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
    from model.evaluation.object_baselines import ClassPrior
    from model.evaluation.paper_tables import PredictorEstimator, evaluate_estimator

    ds = build_dataset(root, DatasetConfig(augmentations=0))
    tax = predictor.taxonomy
    prior = evaluate_estimator(ClassPrior.fit(ds.train, tax), ds.val, tax)
    ceci = evaluate_estimator(PredictorEstimator(predictor), ds.val, tax)
    key = "wasserstein_indexed_category_mean"
    assert ceci[key] < prior[key]


def test_success_probabilities_are_independent_per_affordance(predictor: Predictor) -> None:
    pred = predictor.predict(_building({"r": ["chair", "fabric", "desk"]}))
    assert set(pred.success) == set(pred.affordances) == {"r_0", "r_1"}
    for values in pred.success.values():
        assert all(0.0 < p < 1.0 for p in values.values())


def test_rooms_expect_unobserved_objects_and_observed_ones_raise_it(predictor: Predictor) -> None:
    g = _building({"empty": [], "office": ["desk", "monitor", "chair", "chair"]})
    rooms = predictor.predict(g).rooms
    assert set(rooms) == {"empty", "office"}
    assert 0.0 < rooms["empty"]["chair"]["dragged"] < rooms["office"]["chair"]["dragged"]


def test_a_room_type_label_moves_the_estimates(predictor: Predictor) -> None:
    rooms = {"r": ["sink", "fabric", "container_liquids"]}
    plain = predictor.predict(_building(rooms)).success
    typed = predictor.predict(_building(rooms, {"r": "Bathroom"})).success
    assert plain != typed
    assert typed["r_1"]["wet_surface"] > 0.3


def test_a_composite_room_label_lies_between_its_types(predictor: Predictor) -> None:
    def dragged(label: str) -> float:
        g = _building({"r": ["table", "chair"]}, {"r": label})
        return predictor.predict(g).success["r_1"]["dragged"]

    kitchen, office, tie = dragged("kitchen"), dragged("office"), dragged("Tie: Kitchen & Office")
    assert min(kitchen, office) + 0.02 < tie < max(kitchen, office) - 0.02
    assert dragged("office or kitchen") == pytest.approx(tie, abs=1e-6)  # the order is not read


def _grown_taxonomy(tmp_path: Path) -> Path:
    """A copy of taxonomy.toml with one more class and one more category (over it and `lamp`)."""
    text = taxonomy_module.DEFAULT_TAXONOMY_PATH.read_text(encoding="utf-8")
    assert '"toy",\n]' in text
    text = text.replace('"toy",\n]', '"toy", "lantern",\n]', 1)
    text += (
        "\n[categories.lighting]\n"
        'classes = ["lamp", "lantern"]\n'
        'question = "Which light should I take?"\n'
        'affordances = ["reading", "ambient"]\n'
        'nouns = ["light", "lamp"]\n'
    )
    path = tmp_path / "taxonomy.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_a_category_added_to_the_taxonomy_leaves_the_shipped_model_serving(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The service reads the grown file as today's taxonomy: the model serves as trained, says
    at start-up that it does not know the category, and warns on each object of it."""
    from fastapi.testclient import TestClient

    from service.api.app import create_app
    from tests.service.support import captured_json_log, make_settings

    monkeypatch.setattr(taxonomy_module, "DEFAULT_TAXONOMY_PATH", _grown_taxonomy(tmp_path))
    assert "lighting" in load_taxonomy().categories
    graph = _building({"office": ["desk", "chair", "lamp", "lantern"]})
    app = create_app(make_settings())
    with captured_json_log("ceci.model") as log, TestClient(app) as client:
        reply = client.post("/affordance", json={"graph": graph.to_dict(), "use_labels": False})
        categories = client.get("/taxonomy").json()["categories"]
    assert any("'lighting' (classes lamp, lantern) is unknown to model" in x["msg"] for x in log)
    assert reply.status_code == 200, reply.text
    body = reply.json()
    estimated = {n["id"]: n for n in body["nodes"]}
    assert set(estimated) == {"office_1"} and estimated["office_1"]["category"] == "chair"
    for node in ("office_2", "office_3"):
        assert any(
            f"node {node!r}" in w and "category 'lighting'" in w and "no estimate" in w
            for w in body["warnings"]
        ), body["warnings"]
    assert "lighting" not in categories and "chair" in categories
