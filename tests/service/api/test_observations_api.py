"""Observations in POST /affordance and /plan: observed outcomes are fixed and marked, a negative
is no target, a positive is a certain one, and bad items are a 422 naming each."""

from __future__ import annotations

from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.schemas.requests import MAX_OBSERVATIONS


def _affordance(client: TestClient, graph: dict[str, Any], observations: Any) -> Any:
    return client.post("/affordance", json={"graph": graph, "observations": observations})


def _plan(client: TestClient, graph: dict[str, Any], observations: Any, **extra: Any) -> Any:
    body = {"graph": graph, "task": "fetch a chair to drag", "start": {"node": "corridor"}}
    return client.post("/plan", json=body | {"observations": observations} | extra)


def test_observed_affordances_are_fixed_and_marked(
    client: TestClient, graph: dict[str, Any]
) -> None:
    resp = _affordance(client, graph, [{"node": "chair_1", "affords": {"dragged": False}}])
    assert resp.status_code == 200, resp.text
    nodes = {n["id"]: n for n in resp.json()["nodes"]}
    assert nodes["chair_1"]["success"]["dragged"] == 0.0
    assert nodes["chair_1"]["source"] == "observed"
    assert 0.0 < nodes["chair_1"]["success"]["carried"] < 1.0  # not observed: still estimated


def test_an_observed_negative_is_no_target_and_a_positive_is_certain(
    client: TestClient, graph: dict[str, Any]
) -> None:
    first = _plan(client, graph, [])
    assert first.status_code == 200, first.text
    best = first.json()["targets"][0]["id"]
    no = _plan(client, graph, [{"node": best, "affords": {"dragged": False}}])
    assert no.status_code == 200, no.text
    assert best not in [t["id"] for t in no.json()["targets"]]
    other = no.json()["targets"][0]["id"]
    yes = _plan(client, graph, [{"node": other, "affords": {"dragged": True}}])
    target = next(t for t in yes.json()["targets"] if t["id"] == other)
    assert target["probability"] == 1.0
    room = next(r for r in yes.json()["room_order"] if r["room"] == target["room"])
    assert room["probability"] == 1.0


@pytest.mark.parametrize(
    ("item", "loc", "words"),
    [
        ({"node": "nope", "affords": {"dragged": True}}, ["node"], "not in the graph"),
        ({"node": "corridor", "affords": {"dragged": True}}, ["node"], "room layer"),
        (
            {"node": "chair_1", "affords": {"wet_surface": True}},
            ["affords", "wet_surface"],
            "not an affordance of category 'chair'",
        ),
    ],
)
@pytest.mark.parametrize("route", ["/affordance", "/plan"])
def test_a_bad_observation_is_a_422_naming_the_item(
    client: TestClient,
    graph: dict[str, Any],
    route: str,
    item: dict[str, Any],
    loc: list[str],
    words: str,
) -> None:
    good = {"node": "chair_2", "affords": {"carried": True}}
    call = _affordance if route == "/affordance" else _plan
    resp = call(client, graph, [good, item])
    assert resp.status_code == 422, resp.text
    (error,) = resp.json()["detail"]
    assert error["loc"] == ["body", "observations", 1, *loc]
    assert words in error["msg"]


@pytest.mark.parametrize(
    "observations",
    [
        [{"node": "chair_1", "affords": {}}],  # says nothing
        [{"node": "chair_1", "affords": {"dragged": "yes"}}],  # not a boolean
        [{"node": "chair_1"}],
        [{"node": "chair_1", "affords": {"dragged": True}, "extra": 1}],
        {"chair_1": {"dragged": True}},  # not a list
    ],
)
def test_malformed_observations_are_refused_by_the_schema(
    client: TestClient, graph: dict[str, Any], observations: Any
) -> None:
    resp = _affordance(client, graph, observations)
    assert resp.status_code == 422, resp.text
    assert all(e["loc"][:2] == ["body", "observations"] for e in resp.json()["detail"])


def test_observations_are_bounded(client: TestClient, graph: dict[str, Any]) -> None:
    many = [{"node": "chair_1", "affords": {"dragged": True}}] * (MAX_OBSERVATIONS + 1)
    resp = _affordance(client, graph, many)
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["loc"][:2] == ["body", "observations"]
