"""What `"explain": true` and label evidence (`use_labels`) cost: POST /affordance of one
200-node graph to `ceci serve`, plain, explained and context-only requests alternating over one
keep-alive connection; ratios of the medians."""

from __future__ import annotations

import json
import statistics
from typing import Any

import httpx

from bench.common import Row, building_json
from bench.live_server import LiveServer

NODES = 200
ROUNDS = 80
WARMUP = 5
ROWS = [  # (what, goal): explain vs plain, labels vs context only
    (f"/affordance explain vs plain request, {NODES} nodes", "<= 10x"),
    (f"/affordance use_labels vs context only, {NODES} nodes", "report"),
]


def run(threads: int | None = 1) -> list[Row]:
    graph = building_json(NODES)
    bodies = {
        "context": json.dumps({"graph": graph, "use_labels": False}).encode(),
        "plain": json.dumps({"graph": graph}).encode(),
        "explain": json.dumps({"graph": graph, "explain": True}).encode(),
    }
    env = {"CECI_TORCH_THREADS": str(threads or 1), "CECI_LOG_LEVEL": "warning"}
    with LiveServer(env=env) as server:
        explained = httpx.post(
            f"{server.base_url}/affordance",
            content=bodies["explain"],
            headers={"Content-Type": "application/json"},
        )
        reasons = sum(len(n["explanation"]["reasons"]) for n in explained.json()["nodes"])
        times = server.timed_posts("/affordance", bodies, ROUNDS, WARMUP)
    med = {k: statistics.median(v) for k, v in times.items()}
    ratio = med["explain"] / med["plain"]
    labels_ratio = med["plain"] / med["context"]
    details: dict[str, Any] = {
        "median_ms": med,
        "p90_ms": {k: statistics.quantiles(v, n=10)[-1] for k, v in times.items()},
        "rounds": ROUNDS,
        "reasons_returned": reasons,
        "nodes": len(graph["nodes"]),
    }
    return [
        Row(
            *ROWS[0],
            f"{ratio:.1f}x ({med['explain']:.2f} ms vs {med['plain']:.2f} ms)",
            ratio <= 10.0,
            {**details, "ratio": ratio},
        ),
        Row(
            *ROWS[1],
            f"{labels_ratio:.2f}x ({med['plain']:.2f} ms vs {med['context']:.2f} ms)",
            None,
            {**details, "ratio": labels_ratio},
        ),
    ]
