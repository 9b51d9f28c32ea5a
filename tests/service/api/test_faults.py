"""Faults: unusable checkpoints stop start-up, inference errors are 500s the process survives,
the per-request time limit gives 504, and load over the concurrency limit is shed with 503.

Slow and failing predictors are injected with a dependency override of `get_predictor`; they
block on events rather than on timing where the test needs an ordering.
"""

from __future__ import annotations

import http.client
import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import pytest
import torch
from fastapi.testclient import TestClient

from bench.live_server import LiveServer
from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Predictor
from service.api.app import StartupError, create_app
from service.api.deps import get_predictor
from service.api.error_handlers import INTERNAL_ERROR_LOGGER as ERROR_LOGGER
from tests.service.support import CHECKPOINT, REPO_ROOT, captured_json_log, make_settings


@pytest.fixture
def error_log() -> Iterator[list[dict[str, Any]]]:
    with captured_json_log(ERROR_LOGGER) as lines:
        yield lines


class StubPredictor:
    """Wraps the real predictor: `predict` may raise once, sleep, or wait for an event."""

    def __init__(
        self,
        inner: Predictor,
        fail_first: bool = False,
        sleep_s: float = 0.0,
        gate: threading.Event | None = None,
    ):
        self.inner = inner
        self.taxonomy = inner.taxonomy
        self.info = inner.info
        self.fail_first = fail_first
        self.sleep_s = sleep_s
        self.gate = gate
        self.entered = threading.Semaphore(0)  # released once per predict() call

    def predict(self, graph: SceneGraph, **options: Any) -> Any:
        self.entered.release()
        if self.fail_first:
            self.fail_first = False
            raise RuntimeError("boom: the GPU fell off")
        if self.gate is not None:
            assert self.gate.wait(timeout=60), "the test never opened the gate"
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return self.inner.predict(graph, **options)


@pytest.fixture(scope="module")
def predictor() -> Predictor:
    return Predictor.from_checkpoint(CHECKPOINT)


def _client_with(stub: StubPredictor, **settings: Any) -> TestClient:
    """A client whose predictor is `stub`; its (slow) work runs in worker threads, as a large
    request's would (CECI_INLINE_MAX_BYTES=0), so that the time limit and shedding can act."""
    app = create_app(make_settings(**{"inline_max_bytes": 0, **settings}))
    app.dependency_overrides[get_predictor] = lambda: stub
    return TestClient(app)


# ---------------------------------------------------------------------- start-up
def _mismatched_checkpoint(tmp_path: Path) -> Path:
    raw = torch.load(CHECKPOINT, map_location="cpu", weights_only=True)
    raw["taxonomy"]["classes"][-1] = "vase"  # a class today's taxonomy lacks
    path = tmp_path / "other_taxonomy.pt"
    torch.save(raw, path)
    return path


def _checkpoint(kind: str, tmp_path: Path) -> Path:
    if kind == "missing":
        return tmp_path / "nope.pt"
    if kind == "corrupt":
        path = tmp_path / "corrupt.pt"
        path.write_bytes(b"PK\x03\x04 this is not a checkpoint")
        return path
    return _mismatched_checkpoint(tmp_path)


@pytest.mark.parametrize(
    ("kind", "says"),
    [
        ("missing", r"not found"),
        ("corrupt", r"corrupt or not a checkpoint"),
        ("taxonomy_mismatch", r"contradict: class\(es\) \['vase'\] are missing"),
    ],
)
def test_unusable_checkpoint_fails_startup(tmp_path: Path, kind: str, says: str) -> None:
    path = _checkpoint(kind, tmp_path)
    app = create_app(make_settings(model_path=path))
    with pytest.raises(StartupError, match=says) as info, TestClient(app):
        pass
    assert path.name in str(info.value) and "CECI_MODEL_PATH" in str(info.value)
    assert app.state.predictor is None  # nothing half-loaded stays behind


def test_taxonomy_mismatch_makes_ceci_serve_exit_nonzero(tmp_path: Path) -> None:
    bad = _mismatched_checkpoint(tmp_path)
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "service.cli.main",
            "serve",
            "--port",
            "0",
            "--model-path",
            str(bad),
        ],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode != 0
    assert "other_taxonomy.pt" in proc.stderr and "contradict: class(es) ['vase']" in proc.stderr
    assert "Uvicorn running" not in proc.stderr  # it never listened


# --------------------------------------------------------------------- inference
def test_inference_exception_is_500_with_request_id_and_the_process_keeps_serving(
    predictor: Predictor, graph: dict[str, Any], error_log: list[dict[str, Any]]
) -> None:
    stub = StubPredictor(predictor, fail_first=True)
    with _client_with(stub) as client:
        resp = client.post("/affordance", json={"graph": graph}, headers={"X-Request-ID": "req-42"})
        after = client.post("/affordance", json={"graph": graph})
    assert resp.status_code == 500
    body = resp.json()
    assert body["request_id"] == "req-42" and resp.headers["x-request-id"] == "req-42"
    assert body["detail"][0]["type"] == "internal_error" and "req-42" in body["detail"][0]["msg"]
    assert "boom" not in resp.text  # the internals stay in the log
    (line,) = error_log
    assert line["request_id"] == "req-42" and line["path"] == "/affordance"
    assert "Traceback" in line["exc"] and "RuntimeError: boom" in line["exc"]
    assert after.status_code == 200


def test_500_under_uvicorn_keeps_the_connection_and_logs_the_traceback_once(
    example_graph_data: dict[str, Any],
) -> None:
    """Starlette's 500 handler re-raises the error for the server; the request log, outside it,
    ends it once the 500 is sent, so uvicorn neither logs it again nor closes the connection."""
    body = json.dumps({"graph": example_graph_data})
    headers = {"Content-Type": "application/json", "X-Request-ID": "req-500"}
    with LiveServer(env={"CECI_FAULT_INJECTION": "error", "CECI_LOG_LEVEL": "info"}) as server:
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=60)
        statuses, local_ports = [], []
        for _ in range(2):
            conn.request("POST", "/affordance", body=body, headers=headers)
            resp = conn.getresponse()
            payload = json.loads(resp.read())
            statuses.append(resp.status)
            assert conn.sock is not None
            local_ports.append(conn.sock.getsockname()[1])
            assert resp.getheader("x-request-id") == "req-500"
            assert resp.getheader("connection") is None
        conn.close()
        server.wait_for('"status":500', timeout_s=30, count=2)
        log = list(server.lines)
    assert statuses == [500, 500] and local_ports[0] == local_ports[1]
    assert payload["request_id"] == "req-500"
    assert payload["detail"][0]["type"] == "internal_error"
    tracebacks = [line for line in log if '"unhandled exception"' in line]
    assert len(tracebacks) == 2 and all('"request_id":"req-500"' in t for t in tracebacks)
    assert not any("Exception in ASGI application" in line for line in log)


def test_request_over_the_time_limit_is_504(predictor: Predictor, graph: dict[str, Any]) -> None:
    stub = StubPredictor(predictor, sleep_s=1.5)
    with _client_with(stub, request_timeout_s=0.1) as client:
        resp = client.post("/affordance", json={"graph": graph})
        assert client.get("/healthz").status_code == 200
    assert resp.status_code == 504
    (item,) = resp.json()["detail"]
    assert item["type"] == "timeout" and "0.1 s (CECI_REQUEST_TIMEOUT_S)" in item["msg"]


# ------------------------------------------------------------------ load shedding
def _post_in_thread(client: TestClient, graph: dict[str, Any], out: list[Any]) -> threading.Thread:
    thread = threading.Thread(
        target=lambda: out.append(client.post("/affordance", json={"graph": graph}))
    )
    thread.start()
    return thread


@pytest.mark.parametrize("queue", [0, 1])
def test_requests_over_the_limit_are_shed_with_503_and_retry_after(
    predictor: Predictor, graph: dict[str, Any], queue: int
) -> None:
    """One slot (and `queue` waiting places): one more request than that is refused at once."""
    gate = threading.Event()
    stub = StubPredictor(predictor, gate=gate)
    done: list[Any] = []
    with _client_with(stub, max_concurrency=1, max_queue=queue) as client:
        threads = [_post_in_thread(client, graph, done)]
        assert stub.entered.acquire(timeout=60)  # the first request holds the slot
        if queue:
            threads.append(_post_in_thread(client, graph, done))
            limiter = cast(Any, client.app).middleware_stack  # built on the first request
            deadline = time.monotonic() + 60
            while _admitted(limiter) < 2 and time.monotonic() < deadline:  # second one waits
                time.sleep(0.01)
        shed = client.post("/affordance", json={"graph": graph})
        health = client.get("/healthz")
        gate.set()
        for t in threads:
            t.join(timeout=60)
    assert shed.status_code == 503
    assert shed.headers["retry-after"] == "1"
    (item,) = shed.json()["detail"]
    assert item["type"] == "overloaded" and "CECI_MAX_CONCURRENCY" in item["msg"]
    assert health.status_code == 200  # liveness is never shed
    assert [r.status_code for r in done] == [200] * (1 + queue)


def _admitted(stack: Any) -> int:
    """`admitted` of the ConcurrencyLimitMiddleware in a built middleware stack."""
    from service.api.middleware.concurrency_limit import ConcurrencyLimitMiddleware

    node = stack
    while not isinstance(node, ConcurrencyLimitMiddleware):
        node = node.app
    return node.admitted
