"""The bad-input corpus: each malformed request gets its specific 4xx and an item whose `loc`
names the field and whose `msg` names the problem. Never a 5xx.

Limits of the test client (tests/service/conftest.py): 1,000,000-byte bodies, 1,000 nodes; the
defaults for names (256 characters) and coordinates (±1e6 m).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from fastapi.testclient import TestClient

from tests.service.support import EXAMPLE_GRAPH

Json = dict[str, Any]
PLAN = {"task": "fetch a chair to drag", "start": {"node": "corridor"}}


@dataclass(frozen=True)
class Case:
    """One bad request: `body(graph)` is the JSON value (or raw bytes) to send."""

    name: str
    path: str
    body: Callable[[Json], Any]
    status: int
    loc: list[str | int]
    msg: str  # a fragment of the item's message, naming the problem


def _node(graph: Json, node_id: str) -> Json:
    return next(n for n in graph["nodes"] if n["id"] == node_id)


def _edit(graph: Json, node_id: str, **fields: Any) -> Json:
    _node(graph, node_id).update(fields)
    return graph


def _raw(text: str) -> Callable[[Json], bytes]:
    """A raw body: `text` with `GRAPH` replaced by the example graph's JSON."""
    return lambda g: text.replace("GRAPH", json.dumps(g)).encode()


def _nested(depth: int) -> Callable[[Json], bytes]:
    return lambda g: (
        '{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "room"}], "metadata": {"deep": '
        + "[" * depth
        + "]" * depth
        + "}}}"
    ).encode()


def _cycle(g: Json) -> Json:
    g["nodes"] = [
        {"id": "a", "layer": "room", "label": "room"},
        {"id": "b", "layer": "room", "label": "room"},
    ]
    g["edges"] = [{"source": "a", "target": "b"}, {"source": "b", "target": "a"}]
    return {"graph": g}


def _islands(g: Json) -> Json:
    """Chairs only in `office`; `storage` has no adjacent edge to it."""
    nodes = [
        {"id": "b", "layer": "building", "label": "building"},
        {"id": "office", "layer": "room", "label": "office", "position": [0, 0, 0]},
        {"id": "hall", "layer": "room", "label": "corridor", "position": [5, 0, 0]},
        {"id": "storage", "layer": "room", "label": "storage", "position": [50, 0, 0]},
        {"id": "chair_1", "layer": "object", "label": "chair", "position": [1, 0, 0]},
    ]
    edges = [{"source": "b", "target": r} for r in ("office", "hall", "storage")]
    edges += [
        {"source": "office", "target": "chair_1"},
        {"source": "office", "target": "hall", "relation": "adjacent"},
    ]
    return {"graph": {"nodes": nodes, "edges": edges}, **PLAN, "start": {"node": "storage"}}


def _rooms(n: int) -> Json:
    return {
        "graph": {"nodes": [{"id": f"r{i}", "layer": "room", "label": "room"} for i in range(n)]}
    }


def _example() -> Json:
    data: Json = json.loads(EXAMPLE_GRAPH.read_text(encoding="utf-8"))
    return data


CASES = [
    Case(
        "malformed_json",
        "/affordance",
        _raw('{"graph": {"nodes": [}'),
        422,
        ["body"],
        "malformed JSON",
    ),
    Case(
        "json_not_utf8", "/affordance", lambda g: b'{"graph": "\xff"}', 422, ["body"], "not UTF-8"
    ),
    Case(
        "graph_not_object",
        "/affordance",
        lambda g: {"graph": [1, 2]},
        422,
        ["body", "graph"],
        "valid dictionary",
    ),
    Case(
        "nodes_not_list",
        "/affordance",
        lambda g: {"graph": {"nodes": "all of them"}},
        422,
        ["body", "graph", "nodes"],
        "must be a list",
    ),
    Case(
        "position_wrong_type",
        "/affordance",
        lambda g: {"graph": _edit(g, "chair_1", position="here")},
        422,
        ["body", "graph", "nodes", "chair_1", "position"],
        "3 numbers",
    ),
    Case(
        "max_targets_wrong_type",
        "/plan",
        lambda g: {"graph": g, **PLAN, "options": {"max_targets": "three"}},
        422,
        ["body", "options", "max_targets"],
        "valid integer",
    ),
    Case("missing_graph", "/affordance", lambda g: {}, 422, ["body", "graph"], "Field required"),
    Case(
        "missing_task",
        "/plan",
        lambda g: {"graph": g, "start": {"node": "corridor"}},
        422,
        ["body", "task"],
        "Field required",
    ),
    Case(
        "missing_node_layer",
        "/affordance",
        lambda g: {"graph": {"nodes": [{"id": "r", "label": "room"}]}},
        422,
        ["body", "graph", "nodes", "r", "layer"],
        "unknown layer None",
    ),
    Case(
        "extra_top_level_field",
        "/affordance",
        lambda g: {"graph": g, "colour": "red"},
        422,
        ["body", "colour"],
        "Extra inputs are not permitted",
    ),
    Case(
        "extra_option_field",
        "/plan",
        lambda g: {"graph": g, **PLAN, "options": {"fast": 1}},
        422,
        ["body", "options", "fast"],
        "Extra inputs are not permitted",
    ),
    Case(
        "nan_coordinate",
        "/affordance",
        _raw(
            '{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "room", '
            '"position": [0, NaN, 0]}]}}'
        ),
        422,
        ["body", "graph", "nodes", 0, "position", 1],
        "NaN is not a finite number",
    ),
    Case(
        "infinity_option",
        "/plan",
        _raw(
            '{"graph": GRAPH, "task": "fetch a chair to drag", "start": {"node": "corridor"}, '
            '"options": {"cost_weight": Infinity}}'
        ),
        422,
        ["body", "options", "cost_weight"],
        "Infinity is not a finite number",
    ),
    Case(
        "minus_infinity_start",
        "/plan",
        _raw(
            '{"graph": GRAPH, "task": "fetch a chair to drag", '
            '"start": {"position": [-Infinity, 0, 0]}}'
        ),
        422,
        ["body", "start", "position", 0],
        "-Infinity is not a finite number",
    ),
    Case(
        "overflowing_number",
        "/affordance",
        _raw(
            '{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "room", '
            '"position": [0, 0, 1e400]}]}}'
        ),
        422,
        ["body", "graph", "nodes", 0, "position", 2],
        "1e400 is not a finite number",
    ),
    Case(
        "coordinate_1e308",
        "/affordance",
        lambda g: {"graph": _edit(g, "kitchen", position=[1e308, 0.0, 0.0])},
        422,
        ["body", "graph", "nodes", "kitchen", "position"],
        "beyond ±1e+06 m",
    ),
    Case(
        "start_position_1e308",
        "/plan",
        lambda g: {
            "graph": g,
            "task": "fetch a chair to drag",
            "start": {"position": [0.0, -1e308, 0.0]},
        },
        422,
        ["body", "start", "position"],
        "beyond ±1e+06 m",
    ),
    Case(
        "label_10000_chars",
        "/affordance",
        lambda g: {"graph": _edit(g, "chair_1", label="c" * 10_000)},
        422,
        ["body", "graph", "nodes", "chair_1", "label"],
        "10000 characters long; at most 256",
    ),
    Case(
        "raw_label_10000_chars",
        "/affordance",
        lambda g: {"graph": _edit(g, "chair_1", raw_label="c" * 10_000)},
        422,
        ["body", "graph", "nodes", "chair_1", "raw_label"],
        "at most 256",
    ),
    Case(
        "id_10000_chars",
        "/affordance",
        lambda g: {"graph": {"nodes": [{"id": "r" * 10_000, "layer": "room", "label": "room"}]}},
        422,
        ["body", "graph", "nodes", 0, "id"],
        "10000 characters long",
    ),
    Case(
        "control_char_in_id",
        "/affordance",
        lambda g: {"graph": {"nodes": [{"id": "room\n1", "layer": "room", "label": "room"}]}},
        422,
        ["body", "graph", "nodes", 0, "id"],
        "control character U+000A",
    ),
    Case(
        "escape_sequence_in_label",
        "/affordance",
        lambda g: {"graph": _edit(g, "chair_1", label="\x1b[31mchair")},
        422,
        ["body", "graph", "nodes", "chair_1", "label"],
        "control character U+001B",
    ),
    Case(
        "nested_10000_arrays",
        "/affordance",
        _nested(10_000),
        422,
        ["body"],
        "nested deeper than 1024 levels",
    ),
    Case(
        "duplicate_ids",
        "/affordance",
        lambda g: {
            "graph": {
                **g,
                "nodes": [*g["nodes"], {"id": "chair_1", "layer": "object", "label": "chair"}],
            }
        },
        422,
        ["body", "graph", "nodes", len(_example()["nodes"]), "id"],
        "duplicate node id 'chair_1'",
    ),
    Case(
        "containment_cycle",
        "/affordance",
        _cycle,
        422,
        ["body", "graph", "edges", 0],
        "containment cycle",
    ),
    Case(
        "edge_to_unknown_node",
        "/affordance",
        lambda g: {"graph": {**g, "edges": [{"source": "office", "target": "ghost"}]}},
        422,
        ["body", "graph", "edges", 0],
        "unknown node(s) 'ghost'",
    ),
    Case(
        "empty_graph",
        "/affordance",
        lambda g: {"graph": {"nodes": []}},
        422,
        ["body", "graph", "nodes"],
        "graph is empty",
    ),
    Case(
        "over_node_limit",
        "/affordance",
        lambda g: _rooms(1_001),
        413,
        ["body", "graph", "nodes"],
        "1001 nodes; at most 1000",
    ),
    Case(
        "over_byte_limit",
        "/affordance",
        lambda g: {"graph": g, "pad": "x" * 1_000_001},
        413,
        ["body"],
        "larger than 1000000 bytes",
    ),
    Case(
        "empty_task",
        "/plan",
        lambda g: {"graph": g, **PLAN, "task": ""},
        422,
        ["body", "task", "text"],
        "at least 1 character",
    ),
    Case(
        "unsupported_task",
        "/plan",
        lambda g: {"graph": g, **PLAN, "task": "juggle three flaming torches"},
        422,
        ["body", "task"],
        "supported",
    ),
    Case(
        "unsupported_task_spec",
        "/plan",
        lambda g: {"graph": g, **PLAN, "task": {"category": "chair", "affordance": "eaten"}},
        422,
        ["body", "task"],
        "eaten",
    ),
    Case(
        "unknown_start_node",
        "/plan",
        lambda g: {"graph": g, **PLAN, "start": {"node": "attic"}},
        422,
        ["body", "start", "node"],
        "start node 'attic' is not in the graph",
    ),
    Case(
        "start_in_unreachable_component",
        "/plan",
        _islands,
        422,
        ["body", "start", "node"],
        "no candidate room is reachable from 'storage'",
    ),
]


def _send(client: TestClient, path: str, body: Any) -> Any:
    content = body if isinstance(body, bytes) else json.dumps(body).encode()
    return client.post(path, content=content, headers={"content-type": "application/json"})


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_bad_input_gets_its_4xx_naming_the_problem(
    client: TestClient, graph: Json, case: Case
) -> None:
    resp = _send(client, case.path, case.body(graph))
    assert resp.status_code == case.status, resp.text
    items = resp.json()["detail"]
    matching = [i for i in items if i["loc"] == case.loc]
    assert matching, f"no item at {case.loc}: {items}"
    assert any(case.msg in i["msg"] for i in matching), matching


def test_body_over_byte_limit_is_refused_while_streaming(client: TestClient) -> None:
    """Chunked, with no Content-Length, and not even JSON: refused as too large, not parsed."""

    def chunks() -> Iterator[bytes]:
        yield b'{"graph": '
        for _ in range(300):
            yield b"\x00" * 4096  # 1.2 MB of bytes that would be a JSON error if parsed

    resp = client.post(
        "/affordance", content=chunks(), headers={"content-type": "application/json"}
    )
    assert resp.status_code == 413
    assert resp.json()["detail"][0]["type"] == "body_too_large"


def test_nesting_at_the_limit_is_accepted(client: TestClient) -> None:
    """1,000 levels (under orjson's 1,024) decode and are served: no RecursionError anywhere."""
    resp = _send(client, "/affordance", _nested(1_000)({}))
    assert resp.status_code == 200, resp.text


@pytest.mark.parametrize("node_id", ["stuhl_ü", "椅子-1", "кресло", "chair 🪑"])
def test_unicode_ids_are_accepted(client: TestClient, graph: Json, node_id: str) -> None:
    for edge in graph["edges"]:
        if edge["target"] == "chair_1":
            edge["target"] = node_id
    _node(graph, "chair_1")["id"] = node_id
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 200, resp.text
    assert node_id in {n["id"] for n in resp.json()["nodes"]}


def test_coordinates_at_the_cap_are_accepted_and_finite(client: TestClient, graph: Json) -> None:
    _node(graph, "kitchen")["position"] = [1e6, -1e6, 1e6]
    resp = client.post(
        "/plan", json={"graph": graph, **PLAN, "start": {"position": [-1e6, 1e6, 0]}}
    )
    assert resp.status_code == 200, resp.text
    plan = resp.json()
    assert plan["expected_cost"] >= 0.0 and plan["expected_cost"] < float("inf")
    assert all(r["arrival_cost"] < float("inf") for r in plan["room_order"])


def test_limit_defaults_are_the_settings_defaults() -> None:
    from model.graph.types import GraphLimits
    from service.api.config import Settings

    defaults = {name: f.default for name, f in Settings.model_fields.items()}
    assert GraphLimits.from_settings(Settings(**defaults)) == GraphLimits()


def test_configured_limits_are_enforced_by_the_body_decoder(graph: Json) -> None:
    from service.api.app import create_app
    from tests.service.support import make_settings

    _node(graph, "chair_1")["label"] = "c" * 20
    _node(graph, "kitchen")["position"] = [0.0, 60.0, 0.0]
    settings = make_settings(max_name_chars=12, max_coordinate_m=50.0)
    with TestClient(create_app(settings)) as small:
        resp = _send(small, "/affordance", {"graph": graph})
        ok = _send(small, "/affordance", {"graph": {"nodes": graph["nodes"][:1]}})
    assert resp.status_code == 422, resp.text
    items = {tuple(i["loc"]): i for i in resp.json()["detail"]}
    label = items[("body", "graph", "nodes", "chair_1", "label")]
    assert "20 characters long; at most 12" in label["msg"] and label["type"] == "value_invalid"
    assert "beyond ±50 m" in items[("body", "graph", "nodes", "kitchen", "position")]["msg"]
    assert ok.status_code == 200, ok.text


def test_field_and_graph_problems_are_reported_together(client: TestClient, graph: Json) -> None:
    _node(graph, "chair_1")["position"] = [1.0, 2.0]
    graph["edges"].append({"source": "kitchen", "target": "ghost"})
    resp = _send(client, "/affordance", {"graph": graph})
    assert resp.status_code == 422
    locs = [i["loc"] for i in resp.json()["detail"]]
    assert locs[0] == ["body", "graph", "nodes", "chair_1", "position"]
    assert ["body", "graph", "edges", len(graph["edges"]) - 1] in locs


def test_an_integer_beyond_float_range_in_metadata_is_not_finite(client: TestClient) -> None:
    body = b'{"graph": {"nodes": [{"id": "r", "layer": "room", "label": "room", "metadata": {"n": '
    body += b"1" * 400 + b"}}]}}"
    resp = _send(client, "/affordance", body)
    assert resp.status_code == 422, resp.text
    (item,) = resp.json()["detail"]
    assert item["loc"] == ["body", "graph", "nodes", 0, "metadata", "n"]
    assert item["type"] == "number_not_finite"
