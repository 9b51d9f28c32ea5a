"""GET /metrics: Prometheus text that moves as requests are made; sheds, time-outs, in-flight and
waiting requests come from the middleware's counters; behind the token; off with CECI_METRICS."""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families

from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from service.api.app import create_app
from service.api.deps import get_predictor
from tests.service.support import CHECKPOINT, make_settings

Samples = dict[tuple[str, frozenset[tuple[str, str]]], float]


def scrape(client: TestClient, **headers: str) -> Samples:
    resp = client.get("/metrics", headers=headers)
    assert resp.status_code == 200, resp.text
    assert resp.headers["content-type"].startswith("text/plain")
    out: Samples = {}
    for family in text_string_to_metric_families(resp.text):
        for s in family.samples:
            out[(s.name, frozenset(s.labels.items()))] = s.value
    return out


def value(samples: Samples, name: str, /, **labels: str) -> float:
    """The sample `name` with exactly `labels` (0 when absent: a series not yet created)."""
    return samples.get((name, frozenset(labels.items())), 0.0)


def named(samples: Samples, name: str, /) -> list[dict[str, str]]:
    return [dict(labels) for (n, labels) in samples if n == name]


@pytest.fixture(scope="module")
def metrics_client() -> Iterator[TestClient]:
    """A fresh app (the shared `client` fixture's numbers depend on the tests run before)."""
    with TestClient(create_app(make_settings())) as c:
        yield c


def test_request_counts_latency_and_graph_sizes_move(
    metrics_client: TestClient, graph: dict[str, Any]
) -> None:
    before = scrape(metrics_client)
    ok = {"graph": graph, "task": "fetch a chair to drag", "start": {"node": "corridor"}}
    for _ in range(3):
        assert metrics_client.post("/plan", json=ok).status_code == 200
    assert metrics_client.post("/plan", json={**ok, "task": "juggle"}).status_code == 422
    assert metrics_client.post("/affordance", json={"graph": graph}).status_code == 200
    after = scrape(metrics_client)

    def moved(name: str, /, **labels: str) -> float:
        return value(after, name, **labels) - value(before, name, **labels)

    plan_ok = {"method": "POST", "route": "/plan", "status": "200"}
    assert moved("ceci_http_requests_total", **plan_ok) == 3
    assert moved("ceci_http_requests_total", method="POST", route="/plan", status="422") == 1
    assert moved("ceci_http_request_duration_seconds_count", **plan_ok) == 3
    assert moved("ceci_http_request_duration_seconds_sum", **plan_ok) > 0
    assert moved("ceci_http_request_duration_seconds_bucket", **plan_ok, le="+Inf") == 3
    assert moved("ceci_http_requests_total", method="POST", route="/affordance", status="200") == 1
    # Graph sizes: the four parsed /plan graphs (the 422 task error comes after parsing) and the
    # /affordance one, each of len(graph["nodes"]) nodes.
    n = len(graph["nodes"])
    assert moved("ceci_graph_nodes_count", route="/plan") == 4
    assert moved("ceci_graph_nodes_sum", route="/plan") == 4 * n
    assert moved("ceci_graph_nodes_sum", route="/affordance") == n
    # The scrape before this one is counted too, under its own route.
    assert moved("ceci_http_requests_total", method="GET", route="/metrics", status="200") >= 1


def test_routes_are_templates_and_unknown_paths_one_label(metrics_client: TestClient) -> None:
    for i in range(3):
        assert metrics_client.get(f"/no/such/path/{i}").status_code == 404
    assert metrics_client.get("/viewer/examples/nope").status_code == 404
    samples = scrape(metrics_client)
    routes = {labels["route"] for labels in named(samples, "ceci_http_requests_total")}
    assert "<unmatched>" in routes and "/viewer/examples/{name}" in routes
    assert not any("no/such" in r or r.endswith("/nope") for r in routes)
    assert value(
        samples, "ceci_http_requests_total", method="GET", route="<unmatched>", status="404"
    ) == pytest.approx(3)


def test_model_info_and_process_memory(metrics_client: TestClient) -> None:
    samples = scrape(metrics_client)
    model = metrics_client.get("/readyz").json()["model"]
    assert value(samples, "ceci_model_info", **model) == 1
    (service,) = named(samples, "ceci_service_info")
    assert service["version"] == metrics_client.app.version  # type: ignore[attr-defined]
    assert value(samples, "process_resident_memory_bytes") > 50e6  # torch and the model
    assert value(samples, "ceci_requests_running") == 0
    assert value(samples, "ceci_requests_waiting") == 0


class GatedPredictor:
    """The real predictor, whose `predict` waits for `gate` (and says when it was entered)."""

    def __init__(self, inner: Predictor):
        self.inner = inner
        self.taxonomy = inner.taxonomy
        self.info = inner.info
        self.gate = threading.Event()
        self.entered = threading.Semaphore(0)

    def predict(self, graph: SceneGraph, **options: Any) -> Any:
        self.entered.release()
        assert self.gate.wait(timeout=60), "the test never opened the gate"
        return self.inner.predict(graph, **options)


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint(CHECKPOINT)


def test_running_waiting_shed_and_timeouts_come_from_the_middleware(
    predictor: Predictor, graph: dict[str, Any]
) -> None:
    stub = GatedPredictor(predictor)
    app = create_app(
        make_settings(inline_max_bytes=0, max_concurrency=1, max_queue=1, request_timeout_s=30.0)
    )
    app.dependency_overrides[get_predictor] = lambda: stub
    done: list[int] = []

    def post() -> None:
        done.append(client.post("/affordance", json={"graph": graph}).status_code)

    with TestClient(app) as client:
        first = threading.Thread(target=post)
        first.start()
        assert stub.entered.acquire(timeout=60)  # the first request holds the one slot
        second = threading.Thread(target=post)
        second.start()
        for _ in range(600):  # until the second one waits for the slot
            during = scrape(client)
            if value(during, "ceci_requests_waiting") == 1:
                break
            threading.Event().wait(0.01)
        assert value(during, "ceci_requests_running") == 1
        assert value(during, "ceci_requests_waiting") == 1
        shed = client.post("/affordance", json={"graph": graph})  # no room left: 503 at once
        assert shed.status_code == 503
        stub.gate.set()
        first.join(timeout=60)
        second.join(timeout=60)
        after = scrape(client)
    assert done == [200, 200]
    assert value(after, "ceci_requests_shed_total", reason="queue_full") == 1
    assert value(after, "ceci_requests_shed_total", reason="queue_timeout") == 0
    assert value(after, "ceci_requests_running") == 0 and value(after, "ceci_requests_waiting") == 0
    # The shed request never reached routing, yet it is counted under its route's template.
    assert value(
        after, "ceci_http_requests_total", method="POST", route="/affordance", status="503"
    ) == pytest.approx(1)


def test_timeouts_are_counted(predictor: Predictor, graph: dict[str, Any]) -> None:
    stub = GatedPredictor(predictor)
    app = create_app(make_settings(inline_max_bytes=0, request_timeout_s=0.2))
    app.dependency_overrides[get_predictor] = lambda: stub
    with TestClient(app) as client:
        timer = threading.Timer(1.0, stub.gate.set)  # the thread finishes after the 504
        timer.start()
        assert client.post("/affordance", json={"graph": graph}).status_code == 504
        timer.join()
        samples = scrape(client)
    assert value(samples, "ceci_requests_timed_out_total") == 1
    assert value(
        samples, "ceci_http_requests_total", method="POST", route="/affordance", status="504"
    ) == pytest.approx(1)


def test_metrics_need_the_token_and_can_be_turned_off() -> None:
    with TestClient(create_app(make_settings(api_token="s3cret"))) as client:
        assert client.get("/metrics").status_code == 401
        samples = scrape(client, authorization="Bearer s3cret")
        # The refused scrape is counted too.
        assert value(
            samples, "ceci_http_requests_total", method="GET", route="/metrics", status="401"
        ) == pytest.approx(1)
    with TestClient(create_app(make_settings(metrics=False))) as client:
        assert client.get("/metrics").status_code == 404


def test_openmetrics_when_the_scraper_asks_for_it(metrics_client: TestClient) -> None:
    resp = metrics_client.get("/metrics", headers={"accept": "application/openmetrics-text"})
    assert resp.headers["content-type"].startswith("application/openmetrics-text")
    assert resp.text.rstrip().endswith("# EOF")
