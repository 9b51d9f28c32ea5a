"""A uHumans2-style apartment in Spark-DSG's older encoding (integer semantic labels, no names):
its objects are named by the label space beside it, after the graph's own labelspaces; without
one, a single warning points at the setting; objects under places land in their room."""

from __future__ import annotations

import copy
import json
from collections import Counter
from typing import Any

import pytest

from model.graph.scene_graph import Layer
from model.interop.spark_dsg import LABELSPACE_HINT, from_spark_dsg, load_spark_dsg_json
from model.interop.spark_dsg_io import SPARK_DSG_HEADER, load_spark_dsg
from model.taxonomy.label_space import LabelSpace, load_label_space
from tests.model.interop import apartment

try:
    import spark_dsg as sd
except ImportError:
    sd = None

pytestmark = pytest.mark.skipif(sd is None, reason="spark_dsg (ceci-planner[hydra]) missing")

CHAIRS, TABLES, LAMPS = ["O(0)", "O(1)", "O(2)"], ["O(3)", "O(4)"], ["O(5)", "O(6)"]


def document() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(apartment.GRAPH_FILE.read_text(encoding="utf-8"))
    return data


def label_space() -> LabelSpace:
    return load_label_space(apartment.LABEL_SPACE_FILE)


def object_labels(doc: dict[str, Any], space: LabelSpace | None) -> dict[str, str]:
    graph = load_spark_dsg_json(doc, label_space=space).graph
    return {n.id: n.label for n in graph.nodes_in(Layer.OBJECT)}


def test_the_file_is_what_the_generator_builds() -> None:
    assert apartment.GRAPH_FILE.read_text(encoding="utf-8") == apartment.apartment_text()


def test_the_file_is_in_the_older_encoding_with_unnamed_labels() -> None:
    doc = document()
    assert SPARK_DSG_HEADER not in doc and "layer_ids" in doc
    objects = [n for n in doc["nodes"] if n["attributes"]["type"] == "ObjectNodeAttributes"]
    assert len(objects) == 7
    assert all(o["attributes"]["name"] == "" for o in objects)
    assert Counter(o["attributes"]["semantic_label"] for o in objects) == {
        apartment.CHAIR: 3,
        apartment.TABLE: 2,
        apartment.LAMP: 2,
    }
    dsg = load_spark_dsg(doc).dsg
    kinds = Counter(type(n.attributes).__name__ for n in dsg.nodes)
    assert kinds == {
        "ObjectNodeAttributes": 7,
        "PlaceNodeAttributes": 12,
        "RoomNodeAttributes": 1,
        "AgentNodeAttributes": 10,
    }


def test_the_label_space_beside_it_names_three_chairs_two_tables_two_lamps() -> None:
    converted = load_spark_dsg_json(document(), label_space=label_space())
    labels = {n.id: n.label for n in converted.graph.nodes_in(Layer.OBJECT)}
    assert labels == {
        **dict.fromkeys(CHAIRS, "chair"),
        **dict.fromkeys(TABLES, "table"),
    } | dict.fromkeys(LAMPS, "lamp")
    assert {n.raw_label for n in converted.graph.nodes_in(Layer.OBJECT)} == {
        "chair",
        "table",
        "lamp",
    }
    assert not any("semantic_label" in w for w in converted.warnings)


def test_without_a_label_space_objects_are_unknown_and_one_warning_names_the_setting() -> None:
    converted = load_spark_dsg_json(document())
    assert set(object_labels(document(), None).values()) == {"unknown"}
    about = [w for w in converted.warnings if "semantic_label" in w]
    assert len(about) == 1
    assert "7 object(s)" in about[0] and "labels 7, 12, 19" in about[0]
    assert (
        "CECI_LABELSPACE" in about[0] and "labelspace" in about[0] and LABELSPACE_HINT in about[0]
    )
    # The conversion still works as before: places, the room and the skipped agents.
    graph = converted.graph
    assert len(graph.nodes_in(Layer.PLACE)) == 12 and len(graph.nodes_in(Layer.ROOM)) == 1
    assert any("skipped 10 node(s)" in w for w in converted.warnings)


def test_ids_the_label_space_lacks_are_named_in_one_warning() -> None:
    partial = LabelSpace("partial", {apartment.CHAIR: "chair"})
    converted = load_spark_dsg_json(document(), label_space=partial)
    labels = {n.id: n.label for n in converted.graph.nodes_in(Layer.OBJECT)}
    assert [labels[c] for c in CHAIRS] == ["chair"] * 3
    assert {labels[o] for o in TABLES + LAMPS} == {"unknown"}
    about = [w for w in converted.warnings if "semantic_label" in w]
    assert len(about) == 1 and "'partial'" in about[0] and "labels 12, 19" in about[0]


def test_the_graphs_own_labelspace_comes_before_the_given_one() -> None:
    dsg = load_spark_dsg(document()).dsg
    own = {apartment.CHAIR: "stool", apartment.TABLE: "desk", apartment.LAMP: "lamp"}
    dsg.set_labelspace(sd.Labelspace(own), "OBJECTS")
    graph = from_spark_dsg(dsg, label_space=label_space()).graph
    labels = {n.id: n.raw_label for n in graph.nodes_in(Layer.OBJECT)}
    assert [labels[c] for c in CHAIRS] == ["stool"] * 3
    assert [labels[t] for t in TABLES] == ["desk"] * 2


def test_the_label_space_names_objects_only() -> None:
    doc = document()
    for node in doc["nodes"]:
        if node["attributes"]["type"] == "RoomNodeAttributes":
            node["attributes"]["semantic_label"] = apartment.CHAIR
    graph = load_spark_dsg_json(doc, label_space=label_space()).graph
    assert graph.node("R(0)").label == "room"  # a room is not named from the object labels


def test_objects_under_places_land_in_the_room() -> None:
    converted = load_spark_dsg_json(document(), label_space=label_space())
    graph = converted.graph
    for obj in graph.nodes_in(Layer.OBJECT):
        parent = graph.parent(obj.id)
        assert parent is not None and graph.node(parent).layer is Layer.PLACE
        assert graph.room_of(obj.id) == "R(0)"
    assert graph.objects_in_room("R(0)") == CHAIRS + TABLES + LAMPS
    assert not any("room ancestor" in w for w in graph.warnings + converted.warnings)


def test_an_object_whose_place_has_no_room_stays_in_the_building_with_a_warning() -> None:
    doc = copy.deepcopy(document())
    room, orphan_place = apartment.symbol("R", 0), apartment.symbol("p", 7)  # O(2)'s place
    doc["edges"] = [e for e in doc["edges"] if (e["source"], e["target"]) != (room, orphan_place)]
    graph = load_spark_dsg_json(doc, label_space=label_space()).graph
    assert graph.parent("O(2)") == "p(7)" and graph.room_of("O(2)") is None
    assert graph.ancestor("O(2)", Layer.BUILDING) == "building"  # the synthesized one
    assert graph.room_of("O(0)") == "R(0)"
    about = [w for w in graph.warnings if "'O(2)'" in w]
    assert about == ["object 'O(2)' has no room ancestor; it is treated as lying in the building"]


def test_ids_the_graphs_own_labelspace_lacks_keep_its_warning() -> None:
    dsg = load_spark_dsg(document()).dsg
    dsg.set_labelspace(sd.Labelspace({apartment.CHAIR: "chair"}), "OBJECTS")
    converted = from_spark_dsg(dsg, label_space=label_space())
    labels = {n.id: n.label for n in converted.graph.nodes_in(Layer.OBJECT)}
    assert {labels[o] for o in TABLES + LAMPS} == {"unknown"}  # the graph's own space decides
    about = [w for w in converted.warnings if "semantic_label" in w]
    assert about == ["4 node(s) in layer 2 have a semantic_label with no name in the labelspace"]
