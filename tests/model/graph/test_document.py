"""The graph JSON document: one-pass decoding, the limits in the types, every problem explained."""

from __future__ import annotations

import json
from typing import Any

import msgspec
import pytest

from model.graph.document import document_type, explain, scene_graph_schema
from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.graph.scene_graph import Layer, Node, SceneGraph
from model.graph.types import GraphLimits, node_type
from tests.model.graph.test_scene_graph import small_graph

LIMITS = GraphLimits(max_nodes=10, max_name_chars=16, max_coordinate_m=100.0)


def _decode(data: Any, limits: GraphLimits | None = LIMITS) -> Any:
    return msgspec.json.Decoder(document_type(limits)).decode(json.dumps(data).encode())


def test_decoded_graph_equals_the_parsed_one() -> None:
    decoded = SceneGraph.from_document(_decode(small_graph()))
    parsed = SceneGraph.from_dict(small_graph(), LIMITS)
    assert decoded is not None
    assert decoded.to_dict() == parsed.to_dict() == SceneGraph.from_dict(small_graph()).to_dict()
    assert decoded.room_of("t1") == "r2" and decoded.children("r1") == ["c1", "d1"]


@pytest.mark.parametrize(
    ("field", "value"),
    [("id", "x" * 17), ("label", "y" * 17), ("raw_label", "z" * 17), ("position", [0, 101, 0])],
)
def test_the_decoder_refuses_values_over_the_limits(field: str, value: Any) -> None:
    data = small_graph()
    data["nodes"][4][field] = value
    with pytest.raises(msgspec.ValidationError):
        _decode(data)
    problem = explain(data, LIMITS)[0]  # (with a new id, the edges to 'c1' are dangling too)
    where = 4 if field == "id" else "c1"
    assert problem.loc == ("nodes", where, field) and problem.kind == "value_invalid"
    assert "CECI_MAX_" in problem.msg


def test_too_many_nodes_is_its_own_error_checked_first() -> None:
    data = {"nodes": [{"id": f"r{i}", "layer": "room", "label": ""} for i in range(11)]}
    with pytest.raises(msgspec.ValidationError):
        _decode(data)
    with pytest.raises(GraphTooLargeError, match="11 nodes; at most 10"):
        SceneGraph.from_dict(data, LIMITS)


@pytest.mark.parametrize(
    ("edit", "loc", "fragment"),
    [
        ({"label": "   "}, ("nodes", "c1", "label"), "label must be a non-empty string"),
        ({"label": "ch\tair"}, ("nodes", "c1", "label"), "control character U+0009 at index 2"),
        ({"id": "c\x851"}, ("nodes", 4, "id"), "control character U+0085 at index 1"),
    ],
)
def test_what_the_struct_types_cannot_say_is_checked_after_decoding(
    edit: dict[str, Any], loc: tuple[str | int, ...], fragment: str
) -> None:
    data = small_graph()
    data["nodes"][4].update(edit)
    assert SceneGraph.from_document(_decode(data)) is None  # the caller explains
    problems = explain(data, LIMITS)
    assert problems[0].loc == loc and fragment in problems[0].msg


def test_other_top_level_keys_are_ignored() -> None:
    graph = SceneGraph.from_document(_decode({**small_graph(), "SPARK_DSG_header": {}}))
    assert graph is not None and graph.to_dict() == SceneGraph.from_dict(small_graph()).to_dict()


def test_huge_integers_are_left_to_the_caller() -> None:
    data = small_graph()
    data["nodes"][0]["metadata"] = {"big": [10**400]}
    assert SceneGraph.from_document(_decode(data, None)) is None
    assert SceneGraph.from_dict(data).node("b").metadata == {"big": [10**400]}


def test_graph_level_problems_come_from_the_decoded_document_directly() -> None:
    data = small_graph()
    data["edges"].append({"source": "r1", "target": "ghost"})
    with pytest.raises(SceneGraphError) as info:
        SceneGraph.from_document(_decode(data))
    assert [p.loc for p in info.value.problems] == [("edges", 7)]


def test_limited_nodes_are_nodes() -> None:
    node = SceneGraph.from_dict(small_graph(), LIMITS).node("c1")
    assert isinstance(node, Node) and node_type(LIMITS) is not Node
    assert type(node) is node_type(LIMITS) and node.layer is Layer.OBJECT
    assert SceneGraph.from_dict(small_graph()).node("c1") == Node(
        "c1", Layer.OBJECT, "chair", None, "office chair"
    )


def test_the_schema_comes_from_the_types_with_the_limits() -> None:
    schema = scene_graph_schema(LIMITS)
    node = schema["properties"]["nodes"]["items"]
    assert schema["properties"]["nodes"]["maxItems"] == 10
    assert node["properties"]["id"]["maxLength"] == 16
    assert node["properties"]["layer"]["enum"] == ["building", "room", "place", "object"]
    (position, _null) = node["properties"]["position"]["anyOf"]
    assert position["items"]["maximum"] == 100.0 and position["minItems"] == 3
    assert node["required"] == ["id", "layer", "label"]
    assert "$defs" not in str(schema) and "$ref" not in str(schema)
