"""Per-request cost of the service's ASGI stack, in-process, against a bare app in the same run.

`python -m bench.middleware_overhead [--rounds R] [--per-round K] [--token]` drives the ASGI apps
directly (no sockets, no HTTP client) with a 200-node POST /affordance and a GET /healthz. The
predictor is trivial: it returns the prediction of the real model for that graph, computed once,
so what is timed is routing, body parsing and validation, the middleware, the error handlers'
set-up and response encoding. Two apps are timed in alternating rounds:

- `service`: `create_app(settings)` (every middleware, limit and handler; `--token` turns the
  bearer check on);
- `bare`: a plain `FastAPI()` holding the same routers and the same predictor, with no
  middleware, limits or handlers: the reference.

It prints one JSON object: per path, the median wall microseconds per request of each app, their
difference (the stack's overhead) and ratio, the spread (25th-75th percentile) of each, and the
same medians in CPU time (`time.process_time`: all threads of this process), which other
processes on the machine barely disturb.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import os
import statistics
import sys
import time
from collections.abc import Awaitable, Callable
from typing import Any

from fastapi import FastAPI

from bench.common import building_json, percentile
from model.graph.scene_graph import SceneGraph
from model.nn.predictor import Prediction, Predictor
from model.paths import DEFAULT_CHECKPOINT

ASGIApp = Callable[[dict[str, Any], Any, Any], Awaitable[None]]


class CachedPredictor:
    """Answers every `predict` with one precomputed prediction (the bench's graph is fixed)."""

    def __init__(self, inner: Predictor, graph: SceneGraph):
        self.taxonomy = inner.taxonomy
        self.info = inner.info
        self._prediction = inner.predict(graph)

    def predict(self, graph: SceneGraph, *args: Any, **kwargs: Any) -> Prediction:
        return self._prediction  # label evidence and explanations are not what is timed here


def _scope(method: str, path: str, body: bytes, headers: list[tuple[bytes, bytes]]) -> Any:
    return {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": method,
        "scheme": "http",
        "path": path,
        "raw_path": path.encode(),
        "root_path": "",
        "query_string": b"",
        "headers": [
            (b"host", b"localhost"),  # an allowed host (CECI_ALLOWED_HOSTS)
            (b"content-length", str(len(body)).encode()),
            *headers,
        ],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
        "state": {},
    }


async def _call(app: ASGIApp, method: str, path: str, body: bytes, headers: Any) -> int:
    """One request through `app`; its status."""
    scope = _scope(method, path, body, headers)
    pending = [{"type": "http.request", "body": body, "more_body": False}]
    status = 0

    async def receive() -> dict[str, Any]:
        if pending:
            return pending.pop()
        await asyncio.Event().wait()  # the client never disconnects
        raise AssertionError("unreachable")

    async def send(message: dict[str, Any]) -> None:
        nonlocal status
        if message["type"] == "http.response.start":
            status = int(message["status"])

    await app(scope, receive, send)
    return status


def _apps(token: str | None) -> dict[str, FastAPI]:
    from service.api.app import create_app
    from service.api.config import Settings
    from service.api.routes import affordance, meta, plan

    graph = SceneGraph.from_dict(building_json(200, seed=1))
    predictor = CachedPredictor(Predictor.from_checkpoint(DEFAULT_CHECKPOINT), graph)
    # Every field given, so that no CECI_* variable of the caller's environment leaks in.
    values: dict[str, Any] = {name: f.default for name, f in Settings.model_fields.items()}
    service = create_app(Settings(**{**values, "api_token": token}))
    bare = FastAPI()
    for router in (affordance.router, plan.router, meta.router):
        bare.include_router(router)
    bare.state.settings = service.state.settings
    for app in (service, bare):
        # Set where the lifespan would put it: a dependency override would make FastAPI rebuild
        # every dependency of the route on every request, which is no part of the service's cost.
        app.state.predictor = predictor
    return {"service": service, "bare": bare}


def _quiet_logs() -> None:
    """Keep the request log's formatting in the timing, but write its lines to /dev/null."""
    sink = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - lives as long as the process
    for handler in logging.getLogger("ceci").handlers:
        if isinstance(handler, logging.StreamHandler):
            handler.setStream(sink)


async def _measure(rounds: int, per_round: int, token: str | None) -> dict[str, Any]:
    apps = _apps(token)
    _quiet_logs()
    body = json.dumps({"graph": building_json(200, seed=1)}).encode()
    auth = [(b"authorization", f"Bearer {token}".encode())] if token else []
    requests = {
        "POST /affordance (200 nodes)": (
            "POST",
            "/affordance",
            body,
            [(b"content-type", b"application/json"), *auth],
        ),
        "GET /healthz": ("GET", "/healthz", b"", []),
    }
    out: dict[str, Any] = {}
    for label, (method, path, payload, headers) in requests.items():
        samples: dict[str, list[float]] = {name: [] for name in apps}
        cpu: dict[str, list[float]] = {name: [] for name in apps}
        for name, app in apps.items():  # warm-up, and a check that the request succeeds
            for _ in range(20):
                status = await _call(app, method, path, payload, headers)
                if status != 200:
                    raise RuntimeError(f"{name} {label}: status {status}")
        for _ in range(rounds):
            for name, app in apps.items():
                t0, c0 = time.perf_counter(), time.process_time()
                for _ in range(per_round):
                    await _call(app, method, path, payload, headers)
                samples[name].append((time.perf_counter() - t0) / per_round * 1e6)
                cpu[name].append((time.process_time() - c0) / per_round * 1e6)
        med = {name: statistics.median(v) for name, v in samples.items()}
        cpu_med = {name: statistics.median(v) for name, v in cpu.items()}
        out[label] = {
            "median_us": med,
            "iqr_us": {name: [percentile(v, 25), percentile(v, 75)] for name, v in samples.items()},
            "overhead_us": med["service"] - med["bare"],
            "ratio": med["service"] / med["bare"],
            "cpu_median_us": cpu_med,
            "cpu_overhead_us": cpu_med["service"] - cpu_med["bare"],
            "rounds": rounds,
            "requests_per_round": per_round,
        }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=30)
    p.add_argument("--per-round", type=int, default=50)
    p.add_argument("--token", action="store_true", help="turn the bearer-token check on")
    args = p.parse_args(argv)
    token = "bench-token-0123456789" if args.token else None
    result = asyncio.run(_measure(args.rounds, args.per_round, token))
    json.dump(result, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
