"""What the Prometheus metrics cost: a 200-node POST /affordance through two in-process ASGI
apps (the real model; CECI_METRICS on and off), one request to each in turn, the order swapped
every round. Reports wall p25/p50/p75 and CPU p50 per app, the p50 ratio (the verdict) overall
and per block of rounds, and the metrics' own work per request timed alone (a floor)."""

from __future__ import annotations

import asyncio
import json
import logging
import os
import time
from typing import Any

from bench.common import Row, building_json, percentile
from model.nn.predictor import Predictor
from model.paths import DEFAULT_CHECKPOINT

WHAT = "metrics overhead: p50 of a 200-node POST /affordance, metrics on vs off"
GOAL = "<= 5% slower"
GOAL_RATIO = 1.05


async def _call(app: Any, body: bytes) -> int:
    """One POST /affordance through the ASGI `app`, as uvicorn would deliver it; its status."""
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/affordance",
        "raw_path": b"/affordance",
        "root_path": "",
        "query_string": b"",
        "headers": [
            (b"host", b"localhost"),  # an allowed host (CECI_ALLOWED_HOSTS)
            (b"content-length", str(len(body)).encode()),
            (b"content-type", b"application/json"),
        ],
        "client": ("127.0.0.1", 50000),
        "server": ("127.0.0.1", 8000),
        "state": {},
    }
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


def _quiet_logs() -> None:
    """Keep the request log's formatting in the timing, but write its lines to /dev/null."""
    sink = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115 - lives as long as the process
    for handler in logging.getLogger("ceci").handlers:
        if isinstance(handler, logging.StreamHandler):
            handler.setStream(sink)


def _apps() -> dict[str, Any]:
    import torch

    from service.api.app import create_app
    from service.api.config import Settings

    torch.set_num_threads(1)  # as the service does (CECI_TORCH_THREADS)
    predictor = Predictor.from_checkpoint(DEFAULT_CHECKPOINT)
    values: dict[str, Any] = {name: f.default for name, f in Settings.model_fields.items()}
    apps = {
        "metrics_on": create_app(Settings(**{**values, "metrics": True})),
        "metrics_off": create_app(Settings(**{**values, "metrics": False})),
    }
    for app in apps.values():
        app.state.predictor = predictor  # where the lifespan puts it
    return apps


async def _instrument_us(app: Any, body: bytes, n: int = 2000) -> float:
    """What the metrics add to one request, timed alone: the middleware around a trivial app
    (status 200, no body) plus the graph-size observation, in µs per request."""
    from service.api.metrics import MetricsMiddleware

    metrics = app.state.metrics

    async def trivial(scope: Any, receive: Any, send: Any) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b""})

    wrapped = MetricsMiddleware(trivial, metrics)
    bare_s = wrapped_s = 0.0
    hist = metrics.graph_nodes.labels("/affordance")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            await _call(trivial, body)
        t1 = time.perf_counter()
        for _ in range(n):
            await _call(wrapped, body)
            hist.observe(200)
        t2 = time.perf_counter()
        bare_s, wrapped_s = bare_s + (t1 - t0), wrapped_s + (t2 - t1)
    return (wrapped_s - bare_s) / (3 * n) * 1e6


async def _measure(requests: int, budget_s: float, blocks: int = 6) -> dict[str, Any]:
    apps = _apps()
    _quiet_logs()
    body = json.dumps({"graph": building_json(200, seed=1)}).encode()
    for name, app in apps.items():  # warm-up, and a check that the request succeeds
        for _ in range(30):
            status = await _call(app, body)
            if status != 200:
                raise RuntimeError(f"{name}: status {status}")
    wall: dict[str, list[float]] = {name: [] for name in apps}
    cpu: dict[str, list[float]] = {name: [] for name in apps}
    order = list(apps)
    deadline = time.perf_counter() + budget_s
    done = 0
    while done < requests and time.perf_counter() < deadline:
        for name in order:
            t0, c0 = time.perf_counter(), time.process_time()
            await _call(apps[name], body)
            wall[name].append((time.perf_counter() - t0) * 1e6)
            cpu[name].append((time.process_time() - c0) * 1e6)
        order.reverse()
        done += 1
    stats = {
        name: {
            "p50_us": percentile(v, 50),
            "p25_us": percentile(v, 25),
            "p75_us": percentile(v, 75),
            "cpu_p50_us": percentile(cpu[name], 50),
            "requests": len(v),
        }
        for name, v in wall.items()
    }
    on, off = stats["metrics_on"]["p50_us"], stats["metrics_off"]["p50_us"]
    # The p50 ratio in consecutive blocks of rounds: how much it moves within one run.
    size = max(1, done // blocks)
    block_ratios = [
        percentile(wall["metrics_on"][i : i + size], 50)
        / percentile(wall["metrics_off"][i : i + size], 50)
        for i in range(0, size * blocks, size)
        if len(wall["metrics_on"][i : i + size]) == size
    ]
    return {
        "apps": stats,
        "ratio_p50": on / off,
        "ratio_p50_median_of_blocks": percentile(block_ratios, 50),
        "block_ratios": block_ratios,
        "cpu_ratio_p50": stats["metrics_on"]["cpu_p50_us"] / stats["metrics_off"]["cpu_p50_us"],
        "overhead_p50_us": on - off,
        "instrument_us_per_request": await _instrument_us(apps["metrics_on"], body),
    }


def run(requests: int = 1500, budget_s: float = 60.0) -> list[Row]:
    """The bench row."""
    res = asyncio.run(_measure(requests, budget_s))
    ratio = res["ratio_p50"]
    on, off = res["apps"]["metrics_on"]["p50_us"], res["apps"]["metrics_off"]["p50_us"]
    measured = (
        f"{(ratio - 1) * 100:+.1f}% (p50 {on / 1e3:.2f} vs {off / 1e3:.2f} ms; CPU p50 "
        f"{(res['cpu_ratio_p50'] - 1) * 100:+.1f}%; the metrics' own work "
        f"{res['instrument_us_per_request']:.0f} µs/request)"
    )
    return [Row(WHAT, GOAL, measured, ratio <= GOAL_RATIO, res)]
