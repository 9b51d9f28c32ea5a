"""Planner work bounds: time, traced peak memory and peak RSS growth of `make_plan` (in a fresh
process per run) on grid buildings of R rooms with a chair each, P = 0.5 or 0.01, with doors
(shortest paths) or without (straight lines), up to the limits of `planner.limits` and beyond
(refused); then whole requests at the limits, each through a fresh `ceci serve` (`http_peaks`).
The model is not used: probabilities are stand-ins.

    python -m bench.plan_bounds [--repeats 3] [--out bench/plan_bounds.json] [--http-only]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from bench.common import EXAMPLE, REPO_ROOT

RESULTS = REPO_ROOT / "bench" / "plan_bounds.json"
CASES: list[dict[str, Any]] = [
    {"rooms": r, "adjacent": a, "p": p}
    for r in (100, 500, 1000, 2000)
    for a in (True, False)
    for p in (0.5, 0.01)
] + [
    {"rooms": 700, "adjacent": True, "p": 0.01, "places": 18_000},  # path-work worst case
    {"rooms": 9_999, "adjacent": True, "p": 0.5},  # over MAX_ORDER_ROOMS: refused
]


def building(rooms: int, adjacent: bool, places: int = 0) -> dict[str, Any]:
    """The graph JSON of one case: rooms 5 m apart on a square grid with a chair each, doors
    along the grid when `adjacent`, or `places` on a 1 m grid dealt out to the rooms."""
    nodes: list[dict[str, Any]] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[dict[str, Any]] = []

    def grid(prefix: str, count: int, step: float, layer: str, parent: Any) -> None:
        side = math.ceil(math.sqrt(count))
        for k in range(count):
            x, y, node = step * (k % side), step * (k // side), f"{prefix}{k}"
            nodes.append({"id": node, "layer": layer, "label": layer, "position": [x, y, 0]})
            if layer == "room":
                chair = {"id": f"c{k}", "layer": "object", "label": "chair", "position": [x, y, 1]}
                nodes.append(chair)
            edges.append({"source": parent(k), "target": node})
            if layer == "room":
                edges.append({"source": node, "target": f"c{k}"})
            if layer == "place" or (adjacent and not places):
                for j in ([k - 1] if k % side else []) + ([k - side] if k >= side else []):
                    edges.append({"source": f"{prefix}{j}", "target": node, "relation": "adjacent"})

    grid("r", rooms, 5.0, "room", lambda k: "b")
    grid("p", places, 1, "place", lambda k: f"r{k % rooms}")
    return {"nodes": nodes, "edges": edges}


_CHILD = """
import json, os, sys, time, tracemalloc
from bench.live_server import peak_rss_bytes
from bench.plan_bounds import building
from model.graph.scene_graph import SceneGraph
from model.taxonomy.taxonomy import load_taxonomy
from planner import PlanOptions, StartNode, Task, make_plan
from planner.limits import PlanTooLargeError, WorkBudget
case = json.loads(sys.argv[1])
graph = SceneGraph.from_dict(building(case["rooms"], case["adjacent"], case.get("places", 0)))
p = case["p"]
aff = {f"c{r}": {"dragged": p, "carried": (1 - p) / 2, "stepped": (1 - p) / 2}
       for r in range(case["rooms"])}
tax = load_taxonomy()
before = peak_rss_bytes(os.getpid())  # its own peak (ru_maxrss carries the parent's over exec)
out = {}
for traced in (False, True):
    if traced:
        tracemalloc.start()
    t = time.perf_counter()
    try:
        plan = make_plan(graph, aff, Task("chair", "dragged"), StartNode("r0"), tax,
                         PlanOptions(), budget=WorkBudget())
        out["result"] = f"{plan.method.value}, {len(plan.room_order)} rooms"
    except PlanTooLargeError as exc:
        out["result"] = f"413 ({exc.what[:40]}...)"
    if traced:
        out["traced_peak_mb"] = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()
    else:
        out["seconds"] = time.perf_counter() - t
        out["rss_growth_mb"] = (peak_rss_bytes(os.getpid()) - before) / 2**20
out["nodes"] = len(graph.nodes)
out["edges"] = len(graph.edges)
print(json.dumps(out))
"""


def run_case(case: dict[str, Any], repeats: int) -> dict[str, Any]:
    """Median (and max) over `repeats` fresh processes of one case."""
    runs = []
    for _ in range(repeats):
        done = subprocess.run(
            [sys.executable, "-c", _CHILD, json.dumps(case)],
            cwd=REPO_ROOT,
            capture_output=True,
            text=True,
            timeout=600,
            check=True,
        )
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    seconds = [r["seconds"] for r in runs]
    return {
        **case,
        "nodes": runs[0]["nodes"],
        "edges": runs[0]["edges"],
        "result": runs[0]["result"],
        "seconds_median": round(statistics.median(seconds), 3),
        "seconds_max": round(max(seconds), 3),
        "traced_peak_mb": round(statistics.median(r["traced_peak_mb"] for r in runs), 1),
        "rss_growth_mb": round(statistics.median(r["rss_growth_mb"] for r in runs), 1),
    }


def plan_body(*case: Any) -> bytes:
    """A /plan request body for a chair to drag from r0 in `building(*case)`."""
    task = {"category": "chair", "affordance": "dragged"}
    return json.dumps({"graph": building(*case), "task": task, "start": {"node": "r0"}}).encode()


def _http_cases() -> list[tuple[str, str, Any, int]]:
    """Whole requests at the limits: (name, path, body builder, expected status)."""
    nodes = json.dumps(json.loads(EXAMPLE.read_text())["nodes"]).encode()
    bad_edges = b'{"graph": {"nodes": ' + nodes + b', "edges": [' + b",".join([b"1"] * 4_000_000)
    return [
        (
            "plan, 2,000 candidate rooms (the room limit)",
            "/plan",
            partial(plan_body, 2000, True),
            200,
        ),
        (
            "plan, 700 rooms + 18,000 places (the path-work limit)",
            "/plan",
            partial(plan_body, 700, True, 18_000),
            200,
        ),
        ("plan, 9,999 rooms (refused)", "/plan", partial(plan_body, 9_999, True), 413),
        ("affordance, 4,000,000 bad edges (8 MB)", "/affordance", lambda: bad_edges + b"]}}", 422),
    ]


def http_peaks() -> list[dict[str, Any]]:
    """Each whole request once against `ceci serve` (default settings): status, wall time, the
    response's size, and the growth of the server's peak RSS (VmHWM) it caused."""
    import httpx

    from bench.live_server import LiveServer

    rows = []
    for name, path, make, expect in _http_cases():
        body = make()
        with LiveServer(env={"CECI_LOG_LEVEL": "warning"}) as server:  # a fresh peak each
            before = server.peak_rss_bytes()
            t = time.perf_counter()
            resp = httpx.post(
                server.base_url + path,
                content=body,
                headers={"content-type": "application/json"},
                timeout=120,
            )
            seconds = time.perf_counter() - t
            grown = (server.peak_rss_bytes() - before) / 2**20
            rows.append(
                {
                    "request": name,
                    "body_mb": round(len(body) / 1e6, 2),
                    "status": resp.status_code,
                    "expected": expect,
                    "seconds": round(seconds, 3),
                    "response_kb": round(len(resp.content) / 1024, 1),
                    "peak_rss_growth_mb": round(grown, 1),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bench.plan_bounds", description=__doc__)
    parser.add_argument("--repeats", type=int, default=3, help="processes per case (median)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="results JSON")
    parser.add_argument(
        "--http-only", action="store_true", help="only the whole requests over HTTP"
    )
    args = parser.parse_args(argv)
    if args.http_only:
        print(json.dumps(http_peaks(), indent=2))
        return 0
    rows = []
    for case in CASES:
        rows.append(run_case(case, args.repeats))
        print(json.dumps(rows[-1]), flush=True)
    results = {"planner": rows, "http": http_peaks()}
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
