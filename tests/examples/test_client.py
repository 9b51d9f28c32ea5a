"""examples/client.py against a live `ceci serve` (with a bearer token): typed results that match
the API's JSON, token errors, one-line errors when nothing answers, and the `supported` list on a
task error (in the exception and in the CLI's output)."""

from __future__ import annotations

import importlib.util
import json
import sys
from collections.abc import Iterator
from types import ModuleType
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer, free_port
from tests.service.support import EXAMPLE_GRAPH, REPO_ROOT

TOKEN = "client-s3cret"


def _load_client() -> ModuleType:
    spec = importlib.util.spec_from_file_location(
        "ceci_example_client", REPO_ROOT / "examples" / "client.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


client_mod = _load_client()


@pytest.fixture(scope="module")
def server() -> Iterator[LiveServer]:
    with LiveServer(env={"CECI_API_TOKEN": TOKEN, "CECI_LOG_LEVEL": "warning"}) as live:
        yield live


@pytest.fixture(scope="module")
def graph() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(EXAMPLE_GRAPH.read_text("utf-8"))
    return data


@pytest.fixture
def ceci(server: LiveServer) -> Any:
    return client_mod.CeciClient(server.base_url, token=TOKEN)


def raw_post(server: LiveServer, path: str, body: dict[str, Any]) -> dict[str, Any]:
    resp = httpx.post(
        server.base_url + path, json=body, headers={"authorization": f"Bearer {TOKEN}"}, timeout=60
    )
    assert resp.status_code == 200, resp.text
    out: dict[str, Any] = resp.json()
    return out


def test_health_and_ready(ceci: Any, server: LiveServer) -> None:
    assert ceci.health() == client_mod.Health(status="ok")
    info = ceci.ready()
    assert isinstance(info, client_mod.ModelInfo) and len(info.sha256) == 64


def test_plan_is_typed_and_matches_the_api(
    ceci: Any, server: LiveServer, graph: dict[str, Any]
) -> None:
    plan = ceci.plan(
        graph, "fetch a chair to drag", "corridor", max_targets=3, excluded={"chair_5"}
    )
    raw = raw_post(
        server,
        "/plan",
        {
            "graph": graph,
            "task": "fetch a chair to drag",
            "start": {"node": "corridor"},
            "options": {"max_targets": 3, "excluded": ["chair_5"]},
        },
    )
    assert plan.raw == raw
    assert isinstance(plan.targets[0], client_mod.Target)
    assert [t.id for t in plan.targets] == [t["id"] for t in raw["targets"]]
    assert "chair_5" not in [t.id for t in plan.targets] and len(plan.targets) == 3
    assert [(r.room, r.path) for r in plan.room_order] == [
        (r["room"], r["path"]) for r in raw["room_order"]
    ]
    assert plan.task == client_mod.TaskInfo("chair", "dragged", "fetch a chair to drag")
    assert plan.expected_cost == raw["expected_cost"]
    by_position = ceci.plan(graph, ("chair", "stepped"), (0.0, 0.0, 0.0))
    assert by_position.task.affordance == "stepped" and by_position.targets


def test_affordance_is_typed(ceci: Any, graph: dict[str, Any]) -> None:
    est = ceci.affordance(graph)
    assert [n.id for n in est.nodes][:2] == ["chair_1", "chair_2"]
    first = est.nodes[0]
    assert isinstance(first, client_mod.ObjectEstimate)
    assert sum(first.affordances.values()) == pytest.approx(1.0, abs=1e-5)


def test_task_error_carries_what_is_supported(ceci: Any, graph: dict[str, Any]) -> None:
    with pytest.raises(client_mod.RequestRejected) as info:
        ceci.plan(graph, "juggle the moon", "corridor")
    err = info.value
    assert err.status == 422 and err.problems[0].loc == ["body", "task"]
    assert "dragged" in err.supported["chair"]
    assert str(err).startswith("HTTP 422: body.task: ")


def test_wrong_or_missing_token_is_a_clear_401(server: LiveServer, graph: dict[str, Any]) -> None:
    for token in (None, "nope"):
        with pytest.raises(client_mod.RequestRejected) as info:
            client_mod.CeciClient(server.base_url, token=token).affordance(graph)
        assert info.value.status == 401 and "token" in str(info.value)


def test_server_down_is_one_line_naming_the_url(graph: dict[str, Any]) -> None:
    url = f"http://127.0.0.1:{free_port()}"
    with pytest.raises(client_mod.ServiceUnavailable) as info:
        client_mod.CeciClient(url, timeout_s=5).plan(graph, "fetch a chair to drag", "corridor")
    message = str(info.value)
    assert url in message and "\n" not in message


def test_cli_prints_the_plan_or_the_supported_tasks(
    server: LiveServer, capsys: pytest.CaptureFixture[str]
) -> None:
    args = [str(EXAMPLE_GRAPH), "--start", "corridor", "--url", server.base_url, "--token", TOKEN]
    assert client_mod.main([str(EXAMPLE_GRAPH), "fetch a chair to drag", *args[1:]]) == 0
    out = capsys.readouterr().out
    assert out.startswith("task: chair → dragged") and "via corridor → " in out
    assert client_mod.main([str(EXAMPLE_GRAPH), "juggle the moon", *args[1:]]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: HTTP 422: body.task: ")
    assert "supported tasks" in err and "chair:dragged" in err
    down = f"http://127.0.0.1:{free_port()}"
    assert (
        client_mod.main(
            [str(EXAMPLE_GRAPH), "fetch a chair to drag", "--start", "corridor", "--url", down]
        )
        == 1
    )
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and down in err
