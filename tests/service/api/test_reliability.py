"""Reliability probes that run in process: bounded errors, bounded plans, strict types,
look-alike ids, reserved labels, HEAD, the Host policy, Spark-DSG output captured, and a 504 that
stops the work."""

from __future__ import annotations

import copy
import json
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from bench.plan_bounds import building
from planner.limits import MAX_ORDER_ROOMS, WorkBudget
from service.api import errors
from service.api.app import create_app
from service.api.config import Settings
from tests.service.support import REPO_ROOT, make_settings

JSON = {"content-type": "application/json"}
PLAN = {"task": "fetch a chair to drag", "start": {"node": "corridor"}}


@pytest.fixture(scope="module")
def big_client() -> Iterator[TestClient]:
    """The service's default size limits: 8 MiB bodies, 20,000 nodes."""
    with TestClient(
        create_app(make_settings(max_body_bytes=8 * 1024 * 1024, max_nodes=20_000))
    ) as c:
        yield c


def _more(detail: list[dict[str, Any]]) -> int:
    """The count of the trailing `more_problems` item (0 if none)."""
    last = detail[-1]
    if last["type"] != "more_problems":
        return 0
    return int(last["msg"].split()[0])


# ------------------------------------------------------------------ bounded errors
def test_four_million_bad_edges_give_a_small_exact_error(
    big_client: TestClient, graph: dict[str, Any]
) -> None:
    body = (
        b'{"graph": {"nodes": '
        + json.dumps(graph["nodes"]).encode()
        + b', "edges": ['
        + b",".join([b"1"] * 4_000_000)
        + b"]}}"
    )
    assert len(body) < 8 * 1024 * 1024
    resp = big_client.post("/affordance", content=body, headers=JSON)
    assert resp.status_code == 422
    assert len(resp.content) < min(len(body), 64 * 1024)
    detail = resp.json()["detail"]
    assert len(detail) <= errors.MAX_ERROR_ITEMS + 1
    assert detail[0]["loc"] == ["body", "graph", "edges", 0]
    assert len(detail) - 1 + _more(detail) == 4_000_000  # every problem counted
    assert big_client.get("/healthz").status_code == 200


def test_non_finite_numbers_give_a_small_error(big_client: TestClient) -> None:
    node = b'{"id": "r", "layer": "room", "label": "r", "position": [NaN, 0, 0]}'
    body = b'{"graph": {"nodes": [' + b",".join([node] * 100_000) + b"]}}"
    resp = big_client.post("/affordance", content=body, headers=JSON)
    assert resp.status_code == 422
    assert len(resp.content) < 64 * 1024
    detail = resp.json()["detail"]
    assert detail[0]["type"] == "number_not_finite"
    assert detail[0]["loc"] == ["body", "graph", "nodes", 0, "position", 0]
    assert len(detail) - 1 + _more(detail) == 100_000


def test_duplicate_edges_give_a_small_error(big_client: TestClient, graph: dict[str, Any]) -> None:
    graph["edges"] += [graph["edges"][0]] * 100_000
    body = json.dumps({"graph": graph}).encode()
    resp = big_client.post("/affordance", content=body, headers=JSON)
    assert resp.status_code == 422
    assert len(resp.content) < 64 * 1024
    detail = resp.json()["detail"]
    assert "duplicate edge" in detail[0]["msg"]
    assert len(detail) - 1 + _more(detail) == 100_000


def test_pydantic_errors_are_capped_too(client: TestClient, graph: dict[str, Any]) -> None:
    body = {"graph": graph, **PLAN, "options": {"visited": list(range(10_000))}}
    resp = client.post("/plan", json=body)
    assert resp.status_code == 422
    detail = resp.json()["detail"]
    assert detail[0]["loc"] == ["body", "options", "visited", 0]
    assert len(detail) <= errors.MAX_ERROR_ITEMS + 1
    assert len(detail) - 1 + _more(detail) == 10_000


def test_a_small_bad_request_gets_an_error_no_larger_than_the_floor(client: TestClient) -> None:
    body = b'{"graph": {"nodes": [' + b",".join([b"1"] * 500) + b"]}}"  # 1 KiB, 500 problems
    resp = client.post("/affordance", content=body, headers=JSON)
    assert resp.status_code == 422
    assert len(resp.content) <= errors.MIN_ERROR_BYTES + 1024
    detail = resp.json()["detail"]
    assert len(detail) - 1 + _more(detail) == 500


def test_an_over_long_field_name_is_clipped(client: TestClient, graph: dict[str, Any]) -> None:
    resp = client.post("/affordance", json={"graph": graph, "x" * 100_000: 1})
    assert resp.status_code == 422
    assert len(resp.content) < 2_000
    assert "more chars" in resp.json()["detail"][0]["loc"][-1]


# ------------------------------------------------------------------ bounded plans
def test_a_plan_over_the_room_limit_is_413_naming_it(big_client: TestClient) -> None:
    """A plan within every input limit (9,999 rooms, ~20,000 nodes) but over the room limit."""
    body = {
        "graph": building(9_999, adjacent=True),
        "task": {"category": "chair", "affordance": "dragged"},
        "start": {"node": "r0"},
    }
    resp = big_client.post("/plan", json=body)
    assert resp.status_code == 413, resp.text[:500]
    (item,) = resp.json()["detail"]
    assert item["type"] == "plan_too_large" and item["loc"] == ["body", "graph"]
    assert f"at most {MAX_ORDER_ROOMS:,}" in item["msg"] and "min_probability" in item["msg"]


def test_the_plan_route_hands_the_planner_its_budget(
    client: TestClient, graph: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    import service.api.routes.plan as route

    seen: list[WorkBudget | None] = []
    real = route.plan_body

    def spy(*args: Any) -> dict[str, Any]:
        seen.extend(a for a in args if isinstance(a, WorkBudget))
        return real(*args)

    monkeypatch.setattr(route, "plan_body", spy)
    assert client.post("/plan", json={"graph": graph, **PLAN}).status_code == 200
    (budget,) = seen
    assert isinstance(budget, WorkBudget) and budget.deadline is not None
    assert budget.cancel is not None and not budget.cancel.is_set()


def test_a_504_stops_the_work(graph: dict[str, Any]) -> None:
    """The injected 30 s delay waits on the request's cancel event: the 504 ends it."""
    from service.api.faults import LOGGER_NAME
    from tests.service.support import captured_json_log

    settings = make_settings(fault_injection="delay=30", request_timeout_s=0.3, inline_max_bytes=0)
    with captured_json_log(LOGGER_NAME) as lines, TestClient(create_app(settings)) as c:
        resp = c.post("/affordance", json={"graph": graph})
        assert resp.status_code == 504
        # the middleware returns (and the client gets its answer) only once the work is over
        assert [x["msg"] for x in lines] == [
            "injected delay starts",
            "injected delay stopped: the request was cancelled",
        ]


# ------------------------------------------------------------------ strict input
@pytest.mark.parametrize(
    ("patch", "loc"),
    [
        ({"options": {"max_targets": True}}, ["body", "options", "max_targets"]),
        ({"options": {"min_probability": "0.1"}}, ["body", "options", "min_probability"]),
        ({"options": {"cost_weight": False}}, ["body", "options", "cost_weight"]),
        ({"start": {"position": [True, 0, 0]}}, ["body", "start", "position", 0]),
        ({"start": {"position": ["1", 0, 0]}}, ["body", "start", "position", 0]),
    ],
)
def test_types_are_not_coerced(
    client: TestClient, graph: dict[str, Any], patch: dict[str, Any], loc: list[Any]
) -> None:
    resp = client.post("/plan", json={"graph": graph, **PLAN, **patch})
    assert resp.status_code == 422
    assert any(d["loc"] == loc for d in resp.json()["detail"]), resp.json()


def test_integers_are_still_numbers(client: TestClient, graph: dict[str, Any]) -> None:
    body = {**PLAN, "options": {"cost_weight": 1, "min_probability": 0}}
    body["start"] = {"position": [0, 0, 0]}
    assert client.post("/plan", json={"graph": graph, **body}).status_code == 200


@pytest.mark.parametrize(
    ("new_id", "says"),
    [("chair\u200b_1", "U+200B"), ("chair_1\u202e", "U+202E"), ("\ufeffchair_1", "U+FEFF")],
)
def test_ids_with_invisible_characters_are_422(
    client: TestClient, graph: dict[str, Any], new_id: str, says: str
) -> None:
    graph["nodes"].append({"id": new_id, "layer": "object", "label": "chair"})
    graph["edges"].append({"source": "office", "target": new_id})
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 422
    assert any(says in d["msg"] and d["loc"][-1] == "id" for d in resp.json()["detail"])


def test_ids_differing_only_in_normalization_are_422(
    client: TestClient, graph: dict[str, Any]
) -> None:
    graph["nodes"] += [
        {"id": "caf\u00e9", "layer": "room", "label": "cafe"},
        {"id": "cafe\u0301", "layer": "room", "label": "cafe"},
    ]
    resp = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 422
    assert any("normalization" in d["msg"] for d in resp.json()["detail"])


def test_reserved_labels_stay_objects(client: TestClient, graph: dict[str, Any]) -> None:
    graph["nodes"] += [
        {"id": "odd_1", "layer": "object", "label": "Rooms", "raw_label": "office chair"},
        {"id": "odd_2", "layer": "object", "label": "BUILDING"},
    ]
    graph["edges"] += [
        {"source": "office", "target": "odd_1"},
        {"source": "office", "target": "odd_2"},
    ]
    body = client.post("/affordance", json={"graph": graph}).json()
    by_id = {n["id"]: n for n in body["nodes"]}
    assert by_id["odd_1"]["category"] == "chair"  # its raw label decides
    assert "odd_2" not in by_id  # unknown: no category, but still an object input
    assert any("'odd_1' is labelled 'Rooms'" in w for w in body["warnings"])
    assert any("'odd_2' is labelled 'BUILDING'" in w for w in body["warnings"])


# ------------------------------------------------------------------ HEAD, Host
@pytest.mark.parametrize("path", ["/healthz", "/readyz"])
def test_head_on_the_health_routes(client: TestClient, path: str) -> None:
    resp = client.head(path)
    assert resp.status_code == 200 and resp.content == b""
    assert int(resp.headers["content-length"]) > 0  # the GET body's length


def _settings_without_hosts(**overrides: Any) -> Settings:
    return make_settings(**{"allowed_hosts": None, **overrides})


@pytest.mark.parametrize(
    ("bind", "base_url", "status"),
    [
        ("127.0.0.1", "http://127.0.0.1:8000", 200),
        ("127.0.0.1", "http://localhost:8000", 200),
        ("127.0.0.1", "http://[::1]:8000", 200),
        ("127.0.0.1", "http://attacker.example", 400),
        ("127.0.0.1", "http://127.0.0.1.nip.io", 400),
        ("0.0.0.0", "http://robot.lan:8000", 200),
    ],
)
def test_the_default_host_policy(bind: str, base_url: str, status: int) -> None:
    app = create_app(_settings_without_hosts(host=bind))
    with TestClient(app, base_url=base_url) as c:
        resp = c.get("/healthz")
    assert resp.status_code == status
    if status == 400:
        (item,) = resp.json()["detail"]
        assert item["type"] == "bad_host" and item["loc"] == ["header", "host"]
        assert "x-request-id" in resp.headers


def test_allowed_hosts_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CECI_ALLOWED_HOSTS", "robot.lan, *.fleet.example")
    assert Settings().trusted_hosts() == ["robot.lan", "*.fleet.example"]
    assert Settings(allowed_hosts="::1").trusted_hosts() == ["[::1]"]
    app = create_app(_settings_without_hosts(allowed_hosts=Settings().allowed_hosts))
    for url, status in (("http://a.fleet.example", 200), ("http://localhost", 400)):
        with TestClient(app, base_url=url) as c:
            assert c.get("/healthz").status_code == status


# ------------------------------------------------------------------ library output
def test_a_spark_dsg_header_cannot_forge_output(
    client: TestClient, capfd: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("spark_dsg")
    doc = json.loads((REPO_ROOT / "examples" / "hydra_office_floor.json").read_text())
    doc["SPARK_DSG_header"]["project_name"] = 'x\n{"level":"error","msg":"forged"}\n'
    for version in ({"major": 1, "minor": 0, "patch": 0}, {"major": 99, "minor": 0, "patch": 0}):
        bad = copy.deepcopy(doc)
        bad["SPARK_DSG_header"]["version"] = version
        resp = client.post("/affordance", json={"graph": bad})
        assert resp.status_code in (200, 422)
    out, err = capfd.readouterr()
    assert "forged" not in out and "forged" not in err
    assert all(line.startswith("{") for line in err.splitlines() if line.strip())


def test_concurrent_spark_dsg_loads_capture_only_their_own_output(client: TestClient) -> None:
    pytest.importorskip("spark_dsg")
    doc = json.loads((REPO_ROOT / "examples" / "hydra_office_floor.json").read_text())
    results: list[int] = []
    threads = [
        threading.Thread(
            target=lambda: results.append(
                client.post("/affordance", json={"graph": doc}).status_code
            )
        )
        for _ in range(4)
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert results == [200] * 4


@pytest.mark.parametrize(
    ("change", "status", "says"),
    [
        (lambda d: d.update(nodes=[], edges=[]), 422, "graph is empty"),
        (lambda d: d["nodes"][0].update(partition=-5), 422, "partition is -5"),
        (lambda d: d["nodes"][0].update(layer=-5), 422, "layer is -5"),
        (
            lambda d: d["SPARK_DSG_header"].update(version={"major": 99, "minor": 0, "patch": 0}),
            200,
            "Spark-DSG 99.0.0, newer than",
        ),
    ],
    ids=["empty", "partition", "layer", "version"],
)
def test_spark_dsg_documents_are_checked(
    client: TestClient, change: Any, status: int, says: str
) -> None:
    pytest.importorskip("spark_dsg")
    doc = json.loads((REPO_ROOT / "examples" / "hydra_office_floor.json").read_text())
    change(doc)
    resp = client.post("/affordance", json={"graph": doc})
    assert resp.status_code == status, resp.text
    body = resp.json()
    texts = [d["msg"] for d in body["detail"]] if status != 200 else body["warnings"]
    assert any(says in t for t in texts), texts
