"""Planner work bounds: time and peak memory of `make_plan` as functions of rooms, candidates
and edges, up to the documented limits (`planner.limits`), and the time to refuse beyond them.

    python -m bench.plan_bounds [--repeats 3] [--out bench/plan_bounds.json]

Each case runs in a fresh subprocess (so that its peak RSS, VmHWM, is its own): a building
of R rooms on a square grid 5 m apart, one chair per room (so R candidate rooms), with P = 0.5
(typical) or 0.01 (the whole order matters); `adjacent` edges along the grid (shortest paths)
or none (straight lines); and the shortest-path worst case the limits admit: 700 candidate
rooms among 18,000 places joined in a grid (rooms × (V + 2E) = 0.88 × MAX_PATH_WORK). Reported
per case: median and max wall time of `make_plan` over the repeats, its peak traced allocation
(tracemalloc, numpy included) and the process's peak RSS (VmHWM) above its peak before the
plan. The model is not used: the probabilities are stand-ins.

Then the whole requests at the limits go once each through a fresh `ceci serve` (`http_peaks`):
the two worst plans the limits admit, a refused one, and an 8 MB body of 4,000,000 bad edges;
each reports its status, time, response size and the growth of the server's peak RSS (VmHWM)
over its peak once ready.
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
from pathlib import Path
from typing import Any

from bench.common import REPO_ROOT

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
    """The graph JSON of one case (see the module docstring)."""
    side = math.ceil(math.sqrt(rooms))
    nodes: list[dict[str, Any]] = [{"id": "b", "layer": "building", "label": "building"}]
    edges: list[dict[str, Any]] = []
    for r in range(rooms):
        x, y = 5.0 * (r % side), 5.0 * (r // side)
        nodes.append({"id": f"r{r}", "layer": "room", "label": "room", "position": [x, y, 0]})
        nodes.append({"id": f"c{r}", "layer": "object", "label": "chair", "position": [x, y, 1]})
        edges += [{"source": "b", "target": f"r{r}"}, {"source": f"r{r}", "target": f"c{r}"}]
        if adjacent and not places and r % side:
            edges.append({"source": f"r{r - 1}", "target": f"r{r}", "relation": "adjacent"})
        if adjacent and not places and r >= side:
            edges.append({"source": f"r{r - side}", "target": f"r{r}", "relation": "adjacent"})
    pside = math.ceil(math.sqrt(places)) if places else 0
    for k in range(places):  # a place grid at 1 m spacing, the places dealt out to the rooms
        px, py = k % pside, k // pside
        room = k % rooms
        nodes.append({"id": f"p{k}", "layer": "place", "label": "place", "position": [px, py, 0]})
        edges.append({"source": f"r{room}", "target": f"p{k}"})
        if k % pside:
            edges.append({"source": f"p{k - 1}", "target": f"p{k}", "relation": "adjacent"})
        if k >= pside:
            edges.append({"source": f"p{k - pside}", "target": f"p{k}", "relation": "adjacent"})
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


# Whole requests at the limits, over HTTP: (name, path, body builder, expected status).
def _http_cases() -> list[tuple[str, str, Any, int]]:
    def plan(graph: dict[str, Any]) -> bytes:
        task = {"category": "chair", "affordance": "dragged"}
        return json.dumps({"graph": graph, "task": task, "start": {"node": "r0"}}).encode()

    office = json.loads((REPO_ROOT / "examples" / "office_floor.json").read_text())
    bad_edges = (
        b'{"graph": {"nodes": '
        + json.dumps(office["nodes"]).encode()
        + b', "edges": ['
        + b",".join([b"1"] * 4_000_000)
        + b"]}}"
    )
    return [
        (
            "plan, 2,000 candidate rooms (the room limit)",
            "/plan",
            lambda: plan(building(2000, True)),
            200,
        ),
        (
            "plan, 700 rooms + 18,000 places (the path-work limit)",
            "/plan",
            lambda: plan(building(700, True, 18_000)),
            200,
        ),
        ("plan, 9,999 rooms (refused)", "/plan", lambda: plan(building(9_999, True)), 413),
        ("affordance, 4,000,000 bad edges (8 MB)", "/affordance", lambda: bad_edges, 422),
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
            print(
                f"{name:<55} {len(body) / 1e6:>5.2f} MB → {resp.status_code} (expected "
                f"{expect}) in {seconds:.2f} s, {len(resp.content) / 1024:.1f} KiB back, "
                f"server peak RSS +{grown:.1f} MB",
                flush=True,
            )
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
        row = run_case(case, args.repeats)
        rows.append(row)
        mode = "paths" if case["adjacent"] else "straight"
        extra = f" + {case['places']:,} places" if case.get("places") else ""
        print(
            f"{case['rooms']:>6,} rooms{extra:<16} {mode:<8} P={case['p']:<5} "
            f"{row['nodes']:>6,} nodes {row['edges']:>6,} edges: {row['result']:<26} "
            f"{row['seconds_median']:>7.3f} s (max {row['seconds_max']:.3f}), "
            f"traced peak {row['traced_peak_mb']:>6.1f} MB, RSS +{row['rss_growth_mb']:.1f} MB",
            flush=True,
        )
    results = {"planner": rows, "http": http_peaks()}
    args.out.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
