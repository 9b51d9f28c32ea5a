"""Property tests on the running app with our own graph strategies (tests/service/strategies.py).

On every valid graph: per-object probabilities lie in [0, 1] and sum to 1; every plan target
exists and has the task's category; `room_order` has no duplicates; the expected cost is finite
and non-negative whenever every candidate is reachable; every number in a response is finite.
Every near-valid graph gets a 4xx whose items name where the problem is, never a 5xx.
"""

from __future__ import annotations

import json
import math
from typing import Any

from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.service.api.strategies import near_valid_graphs, plan_requests, scene_graphs

EXAMPLES = settings(
    max_examples=100,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _numbers(value: Any) -> list[float]:
    if isinstance(value, bool):
        return []
    if isinstance(value, int | float):
        return [float(value)]
    if isinstance(value, dict):
        return [x for v in value.values() for x in _numbers(v)]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return []


def _check_distributions(nodes: list[dict[str, Any]], graph: dict[str, Any]) -> None:
    ids = {n["id"] for n in graph["nodes"]}
    for entry in nodes:
        assert entry["id"] in ids
        probs = list(entry["affordances"].values())
        assert probs and all(0.0 <= p <= 1.0 for p in probs), entry
        assert math.isclose(sum(probs), 1.0, abs_tol=1e-6), entry


@EXAMPLES
@given(graph=scene_graphs())
def test_affordances_are_distributions_on_valid_graphs(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert all(math.isfinite(x) for x in _numbers(body))
    _check_distributions(body["nodes"], graph)


@EXAMPLES
@given(body=plan_requests())
def test_plan_invariants_on_valid_graphs(client: TestClient, body: dict[str, Any]) -> None:
    resp = client.post("/plan", json=body)
    if resp.status_code == 422:  # only allowed reason: nothing reachable from the start room
        (item,) = resp.json()["detail"]
        assert item["loc"] == ["body", "start", "node"] and item["type"] == "start_invalid"
        assert "reachable" in item["msg"]
        return
    assert resp.status_code == 200, resp.text
    plan = resp.json()
    assert all(math.isfinite(x) for x in _numbers(plan))
    category = body["task"]["category"]
    _check_distributions(plan["affordances"], body["graph"])
    of_category = {a["id"] for a in plan["affordances"] if a["category"] == category}
    assert all(a["category"] == category for a in plan["affordances"])
    for target in plan["targets"]:
        assert target["id"] in of_category
        assert 0.0 <= target["probability"] <= 1.0
    rooms = [r["room"] for r in plan["room_order"]]
    assert len(rooms) == len(set(rooms))
    room_ids = {n["id"] for n in body["graph"]["nodes"] if n["layer"] == "room"}
    assert set(rooms) <= room_ids
    if not plan["unreachable"]:
        assert math.isfinite(plan["expected_cost"]) and plan["expected_cost"] >= 0.0
    assert 0.0 <= plan["success_probability"] <= 1.0 + 1e-12


@EXAMPLES
@given(case=near_valid_graphs(), path=st.sampled_from(["/affordance", "/plan"]))
def test_near_valid_graphs_get_a_4xx_naming_the_field(
    client: TestClient, case: tuple[str, dict[str, Any]], path: str
) -> None:
    defect, graph = case
    body: dict[str, Any] = {"graph": graph}
    if path == "/plan":
        body |= {"task": {"category": "chair", "affordance": "dragged"}, "start": {"node": "r0"}}
    resp = client.post(
        path,
        content=json.dumps(body, allow_nan=True).encode(),
        headers={"content-type": "application/json"},
    )
    assert 400 <= resp.status_code < 500, (defect, resp.status_code, resp.text)
    items = resp.json()["detail"]
    assert items, defect
    for item in items:
        assert item["loc"][:2] == ["body", "graph"] and len(item["loc"]) >= 3, (defect, item)
        assert item["msg"], (defect, item)
