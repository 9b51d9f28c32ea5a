"""What `"explain": true` costs against a plain request, and what label evidence costs.

`python -m bench.explain_bench` starts `ceci serve` (one worker, CECI_TORCH_THREADS) on
loopback, then alternates plain and explained POST /affordance requests for the same 200-node
graph over one keep-alive connection, so drift hits both alike; the ratio is of the medians
measured in that run. A second row times `use_labels` (the default) against the context-only
request the same way.
"""

from __future__ import annotations

import http.client
import json
import statistics
import sys
import time
from typing import Any

from bench.common import Row, building_json
from bench.live_server import LiveServer

NODES = 200
ROUNDS = 80
WARMUP = 5
EXPLAIN_WHAT = f"/affordance explain vs plain request, {NODES} nodes"
EXPLAIN_GOAL = "<= 10x"
LABELS_WHAT = f"/affordance use_labels vs context only, {NODES} nodes"
LABELS_GOAL = "report"
ROWS = [(EXPLAIN_WHAT, EXPLAIN_GOAL), (LABELS_WHAT, LABELS_GOAL)]


def _post(conn: http.client.HTTPConnection, body: bytes) -> tuple[float, bytes]:
    t0 = time.perf_counter()
    conn.request("POST", "/affordance", body, {"Content-Type": "application/json"})
    resp = conn.getresponse()
    data = resp.read()
    elapsed = time.perf_counter() - t0
    if resp.status != 200:
        raise RuntimeError(f"POST /affordance: {resp.status} {data[:300]!r}")
    return elapsed, data


def alternate(port: int, bodies: dict[str, bytes], rounds: int = ROUNDS) -> dict[str, list[float]]:
    """Seconds per request of each body, one of each per round, after WARMUP rounds."""
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    times: dict[str, list[float]] = {k: [] for k in bodies}
    try:
        for i in range(WARMUP + rounds):
            for name, body in bodies.items():
                elapsed, _ = _post(conn, body)
                if i >= WARMUP:
                    times[name].append(elapsed)
    finally:
        conn.close()
    return times


def run(threads: int | None = 1) -> list[Row]:
    graph = building_json(NODES)
    bodies = {
        "context": json.dumps({"graph": graph, "use_labels": False}).encode(),
        "plain": json.dumps({"graph": graph}).encode(),
        "explain": json.dumps({"graph": graph, "explain": True}).encode(),
    }
    env = {"CECI_TORCH_THREADS": str(threads or 1), "CECI_LOG_LEVEL": "warning"}
    with LiveServer(env=env) as server:
        _, explained = _post(
            http.client.HTTPConnection("127.0.0.1", server.port), bodies["explain"]
        )
        reasons = sum(len(n["explanation"]["reasons"]) for n in json.loads(explained)["nodes"])
        times = alternate(server.port, bodies)
    med = {k: statistics.median(v) * 1e3 for k, v in times.items()}
    ratio = med["explain"] / med["plain"]
    labels_ratio = med["plain"] / med["context"]
    details: dict[str, Any] = {
        "median_ms": med,
        "p90_ms": {k: statistics.quantiles(v, n=10)[-1] * 1e3 for k, v in times.items()},
        "rounds": ROUNDS,
        "reasons_returned": reasons,
        "nodes": len(graph["nodes"]),
    }
    return [
        Row(
            EXPLAIN_WHAT,
            EXPLAIN_GOAL,
            f"{ratio:.1f}x ({med['explain']:.2f} ms vs {med['plain']:.2f} ms)",
            ratio <= 10.0,
            {**details, "ratio": ratio},
        ),
        Row(
            LABELS_WHAT,
            LABELS_GOAL,
            f"{labels_ratio:.2f}x ({med['plain']:.2f} ms vs {med['context']:.2f} ms)",
            None,
            {**details, "ratio": labels_ratio},
        ),
    ]


def main() -> int:
    for row in run():
        print(f"{row.what}: {row.measured} (goal {row.goal}, met {row.met})")
        print(json.dumps(row.details))
    return 0


if __name__ == "__main__":
    sys.exit(main())
