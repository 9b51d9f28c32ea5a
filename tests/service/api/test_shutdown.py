"""SIGTERM on `ceci serve`: the request in flight completes with 200, then the process exits 0,
with one worker and with two (`CECI_WORKERS=2`, uvicorn's supervisor).

The server runs as a subprocess with the test-only `CECI_FAULT_INJECTION=delay=1`, which makes
each prediction log "injected delay starts" and sleep 1 s: the signal is sent once that line
shows the request is inside inference, and the log shows every worker shutting down before the
request's own log line (written when it completes).
"""

from __future__ import annotations

import threading
from typing import Any

import httpx
import pytest

from bench.live_server import LiveServer


@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_drains_the_request_in_flight_then_exits_0(
    example_graph_data: dict[str, Any], workers: int
) -> None:
    result: dict[str, Any] = {}
    env = {
        "CECI_FAULT_INJECTION": "delay=1",
        "CECI_LOG_LEVEL": "info",
        "CECI_WORKERS": str(workers),
    }
    with LiveServer(env=env) as server:
        server.wait_for('"model loaded"', timeout_s=90, count=workers)

        def call() -> None:
            try:
                result["resp"] = httpx.post(
                    f"{server.base_url}/affordance", json={"graph": example_graph_data}, timeout=60
                )
            except httpx.HTTPError as exc:  # reported by the assertion below
                result["error"] = exc

        client = threading.Thread(target=call)
        client.start()
        server.wait_for("injected delay starts", timeout_s=60)
        server.terminate()
        client.join(timeout=60)
        code = server.wait(timeout_s=60)
        lines = list(server.lines)
    log = "\n".join(lines)
    assert "error" not in result, result.get("error")
    resp = result["resp"]
    assert resp.status_code == 200, resp.text
    assert {n["id"] for n in resp.json()["nodes"]} >= {"chair_1", "chair_2"}
    assert code == 0, log[-2000:]
    stops = [i for i, line in enumerate(lines) if "Shutting down" in line]
    (answered,) = [i for i, line in enumerate(lines) if '"route":"/affordance"' in line]
    assert len(stops) == workers and max(stops) < answered, log[-2000:]
