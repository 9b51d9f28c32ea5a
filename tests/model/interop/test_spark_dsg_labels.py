"""Spark-DSG: Hydra's label names go through label evidence and the open vocabulary, and the
annotated copy carries each estimate's source and explanation."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import pytest

from model.interop.spark_dsg import from_spark_dsg
from model.interop.spark_dsg_export import annotate_spark_dsg, extra_metadata
from model.interop.spark_dsg_io import save_spark_dsg
from model.nn.predictor import Predictor
from service.pipeline import node_affordances

try:
    import spark_dsg as sd
except ImportError:
    sd = None

requires_dsg = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")


def hydra_kitchen() -> Any:
    """A kitchen with an office chair, a fridge and an object named in free text."""
    dsg = sd.DynamicSceneGraph()

    def add(layer: str, s: Any, cls: str, pos: list[float], **fields: Any) -> None:
        attrs = getattr(sd, cls)()
        attrs.position = pos
        for k, v in fields.items():
            setattr(attrs, k, v)
        assert dsg.add_node(layer, s, attrs)

    add("ROOMS", sd.NodeSymbol("R", 0), "RoomNodeAttributes", [0.0, 0.0, 1.0])
    add("OBJECTS", sd.NodeSymbol("O", 0), "ObjectNodeAttributes", [0, 1, 0], name="office chair")
    add("OBJECTS", sd.NodeSymbol("O", 1), "ObjectNodeAttributes", [1, 1, 0], name="refrigerator")
    add(
        "OBJECTS",
        sd.NodeSymbol("O", 2),
        "ObjectNodeAttributes",
        [2, 1, 0],
        name="white plastic bin",
    )
    for i in range(3):
        assert dsg.insert_edge(sd.NodeSymbol("R", 0), sd.NodeSymbol("O", i))
    return dsg


def test_extra_metadata_keeps_source_and_explanation_only() -> None:
    nodes = [
        {"id": "a", "affordances": {}, "source": "label", "explanation": {"reasons": []}},
        {"id": "b", "affordances": {}},
    ]
    assert extra_metadata(nodes) == {"a": {"source": "label", "explanation": {"reasons": []}}}


@requires_dsg
def test_hydra_names_are_evidence_and_the_copy_says_so(tmp_path: Path) -> None:
    dsg = hydra_kitchen()
    converted = from_spark_dsg(dsg)
    graph = converted.graph
    assert graph.node("O(0)").raw_label == "office chair"
    predictor = Predictor.from_checkpoint()
    prediction = predictor.predict(graph, use_labels=True, explain=True)
    assert prediction.sources["O(0)"] == "label"
    assert prediction.affordances["O(0)"]["dragged"] >= 0.9
    if importlib.util.find_spec("wordllama") is not None:  # free text: the open vocabulary
        assert prediction.categories["O(2)"] == "container_solids"
        assert any("'white plastic bin'" in w for w in prediction.warnings)
    nodes = node_affordances(graph, prediction)
    annotated = annotate_spark_dsg(
        dsg,
        {n["id"]: n["affordances"] for n in nodes},
        None,
        converted.id_map,
        extra_metadata(nodes),
    )
    path = save_spark_dsg(annotated, tmp_path / "annotated.json", include_mesh=False)
    reloaded = sd.DynamicSceneGraph.load(str(path))
    meta = dict(reloaded.get_node(sd.NodeSymbol("O", 0)).attributes.metadata.get())
    assert meta["affordance_source"] == "label"
    assert meta["affordance_explanation"]["context_nodes"] == 2  # the other two objects
    assert meta["affordance"] == pytest.approx(prediction.affordances["O(0)"])
