"""End-to-end HTTP benchmarks: `ceci serve` (uvicorn, one worker) on 127.0.0.1, a client process.

The server (`bench.live_server`) serves the shipped checkpoint. The load comes from
`bench.http_client` in a separate process, over keep-alive connections. Rows: /affordance
latency at 200 and 10,000 nodes, /plan latency at 200 nodes with 8 candidate rooms, the
/affordance latencies at 200 and 10,000 nodes as ratios to one forward pass of a plain
torch_geometric 9-layer GCNConv network at width 128 on the same graph (`bench.reference_gcn`,
timed in this process while the server idles), throughput with 8 concurrent clients, the
server's peak RSS after that load (VmHWM) and the cold start (process start until /readyz
answers 200).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import httpx

from bench.common import REPO_ROOT, Row, building_json, percentile, skipped
from bench.live_server import LiveServer, LiveServerError
from model.paths import DEFAULT_CHECKPOINT

PLAN_ROOMS = 8
PLAN_CATEGORY = ("chair", "dragged")
FILLER_CLASS = "table"  # a class with no affordance category


class BenchServerError(RuntimeError):
    """A load run or a sanity request failed; the message says how."""


def load(
    port: int,
    path: str,
    body_file: Path,
    requests: int,
    concurrency: int = 1,
    warmup: int = 5,
    budget_s: float = 20.0,
) -> dict[str, Any]:
    """Run `bench.http_client` in its own process; its JSON result."""
    flags = {
        "port": port,
        "path": path,
        "body": body_file,
        "requests": requests,
        "concurrency": concurrency,
        "warmup": warmup,
        "budget-s": budget_s,
    }
    cmd = [sys.executable, "-m", "bench.http_client"]
    cmd += [arg for name, value in flags.items() for arg in (f"--{name}", str(value))]
    out = subprocess.run(
        cmd, cwd=REPO_ROOT, capture_output=True, timeout=budget_s + 180, check=False
    )
    if out.returncode != 0:
        raise BenchServerError(f"http_client failed ({out.returncode}): {out.stderr[-2000:]!r}")
    result: dict[str, Any] = json.loads(out.stdout)
    return result


def _load(
    srv: LiveServer,
    path: str,
    body_file: Path,
    requests: int,
    concurrency: int = 1,
    warmup: int = 5,
    budget_s: float = 20.0,
) -> dict[str, Any]:
    """`load` plus the server's CPU milliseconds per request (warm-up requests included).

    CPU time per request barely moves when other processes share the cores, so it is a
    steadier figure than wall-clock latency on a busy machine.
    """
    cpu0 = srv.cpu_s()
    result = load(srv.port, path, body_file, requests, concurrency, warmup, budget_s)
    served = len(result["latencies_s"]) + warmup * concurrency
    result["server_cpu_ms_per_request"] = (srv.cpu_s() - cpu0) * 1e3 / max(served, 1)
    return result


def plan_graph(nodes: int = 200, rooms_with_targets: int = PLAN_ROOMS) -> dict[str, Any]:
    """A synthetic building whose task-category objects lie in exactly `rooms_with_targets` rooms.

    Category objects outside the first `rooms_with_targets` rooms become `FILLER_CLASS`; each of
    those rooms with none gets its first object turned into one.
    """
    graph = building_json(nodes, seed=2)
    category_class = PLAN_CATEGORY[0]
    by_id = {n["id"]: n for n in graph["nodes"]}
    rooms = [n["id"] for n in graph["nodes"] if n["layer"] == "room"]
    keep = set(rooms[:rooms_with_targets])
    contents: dict[str, list[str]] = {r: [] for r in rooms}
    for e in graph.get("edges", []):
        rel = e.get("relation", "contains")
        if (
            rel == "contains"
            and e["source"] in contents
            and by_id[e["target"]]["layer"] == "object"
        ):
            contents[e["source"]].append(e["target"])
    for room, objs in contents.items():
        for oid in objs:
            if by_id[oid]["label"] == category_class and room not in keep:
                by_id[oid]["label"] = FILLER_CLASS
        if room in keep and objs and not any(by_id[o]["label"] == category_class for o in objs):
            by_id[objs[0]]["label"] = category_class
    return graph


def _write(path: Path, body: Mapping[str, Any]) -> Path:
    path.write_text(json.dumps(body), encoding="utf-8")
    return path


def _latency(result: Mapping[str, Any]) -> dict[str, Any]:
    """p50 and p99 in ms of a load run's latencies, with its counts (none ok: BenchServerError)."""
    lat = [x * 1e3 for x in result["latencies_s"]]
    if not lat:
        raise BenchServerError(f"no successful request: {dict(result)!r}")
    return {
        "p50_ms": percentile(lat, 50),
        "p99_ms": percentile(lat, 99),
        "requests": len(lat),
        "errors": result["errors"],
        "server_cpu_ms_per_request": result["server_cpu_ms_per_request"],
    }


def _plan_rooms(srv: LiveServer, body_file: Path) -> int:
    """Rooms in the plan's room order (sanity check that the payload has 8 candidate rooms)."""
    resp = httpx.post(
        f"{srv.base_url}/plan",
        content=body_file.read_bytes(),
        headers={"Content-Type": "application/json"},
        timeout=30,
    )
    if resp.status_code != 200:
        raise BenchServerError(f"/plan returned {resp.status_code}: {resp.text[:500]}")
    return len(resp.json()["room_order"])


GOALS = {
    "aff200": "p50 <= 4 ms, p99 <= 10 ms",
    "plan200": "p50 <= 6 ms",
    "aff10k": "p50 <= 60 ms",
    "ratio200": "<= 1.0x",
    "ratio10k": "<= 1.0x",
    "throughput": ">= 300 req/s, 0 errors",
    "rss": "<= 450 MB",
    "cold": "<= 4 s",
}
WHAT = {
    "aff200": "/affordance over HTTP, 200 nodes",
    "plan200": f"/plan over HTTP, 200 nodes, {PLAN_ROOMS} candidate rooms",
    "aff10k": "/affordance over HTTP, 10,000 nodes",
    "ratio200": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 200 nodes",
    "ratio10k": "/affordance p50 vs one 9-layer GCNConv forward (width 128), 10,000 nodes",
    "throughput": "/affordance throughput, 200 nodes, 8 concurrent clients",
    "rss": "serving process peak RSS after the load",
    "cold": "cold start (process start to /readyz 200)",
}


def _ratio_row(
    key: str,
    srv: LiveServer,
    body_file: Path,
    graph: Mapping[str, Any],
    rounds: int,
    per_round: int,
) -> Row:
    """The /affordance p50 over one reference GCN forward's median on the same graph.

    Both are measured in alternating rounds (`per_round` requests, then as many forwards, up to
    10), so that drift on a shared machine hits both sides alike.
    """
    from bench.reference_gcn import prepare

    forward, info = prepare(graph)
    forward()  # warm-up
    latencies: list[float] = []
    forwards: list[float] = []
    for _ in range(rounds):
        r = load(srv.port, "/affordance", body_file, requests=per_round, warmup=1, budget_s=20)
        latencies += [x * 1e3 for x in r["latencies_s"]]
        for _ in range(min(per_round, 10)):
            t0 = time.perf_counter()
            forward()
            forwards.append((time.perf_counter() - t0) * 1e3)
    if not latencies:
        raise BenchServerError("no successful request in the ratio rounds")
    p50, gcn = percentile(latencies, 50), percentile(forwards, 50)
    ratio = p50 / gcn
    return Row(
        WHAT[key],
        GOALS[key],
        f"{ratio:.2f}x ({p50:.2f} ms vs {gcn:.2f} ms)",
        ratio <= 1.0,
        {
            "ratio": ratio,
            "request_p50_ms": p50,
            "gcn_forward_median_ms": gcn,
            "requests": len(latencies),
            "forwards": len(forwards),
            "rounds": rounds,
            **info,
        },
    )


def run(cold_starts: int = 3, env: Mapping[str, str] | None = None) -> list[Row]:
    """Every HTTP row; when the server fails, every row is skipped, saying why."""
    with tempfile.TemporaryDirectory(prefix="ceci-bench-") as tmp:
        work = Path(tmp)
        try:
            return _run(work, cold_starts, env)
        except (
            BenchServerError,
            LiveServerError,
            subprocess.TimeoutExpired,
            OSError,
        ) as exc:
            why = f"server error: {str(exc).splitlines()[0][:200]}"
            rows = [skipped(WHAT[k], GOALS[k], why) for k in GOALS]
            rows[0].details["error"] = str(exc)[-3000:]
            return rows


def _run(work: Path, cold_starts: int, env: Mapping[str, str] | None) -> list[Row]:
    small = building_json(200, seed=1)
    big = building_json(10_000, seed=1)
    aff_small = _write(work / "aff200.json", {"graph": small})
    aff_big = _write(work / "aff10k.json", {"graph": big})
    plan_small = _write(
        work / "plan200.json",
        {
            "graph": plan_graph(200),
            "task": {"category": PLAN_CATEGORY[0], "affordance": PLAN_CATEGORY[1]},
            "start": {"node": "room_0"},
        },
    )
    common = {"weights": DEFAULT_CHECKPOINT.name, "env": dict(env or {})}
    args = ["--model-path", str(DEFAULT_CHECKPOINT)]
    rows: list[Row] = []
    colds: list[float] = []
    with LiveServer(env, args) as srv:
        colds.append(srv.cold_start_s)
        s = _latency(_load(srv, "/affordance", aff_small, requests=400, warmup=20, budget_s=10))
        rows.append(
            Row(
                WHAT["aff200"],
                GOALS["aff200"],
                f"p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms",
                s["p50_ms"] <= 4.0 and s["p99_ms"] <= 10.0 and s["errors"] == 0,
                {**s, "nodes": len(small["nodes"]), **common},
            )
        )
        plan_rooms = _plan_rooms(srv, plan_small)
        s = _latency(_load(srv, "/plan", plan_small, requests=300, warmup=20, budget_s=10))
        rows.append(
            Row(
                WHAT["plan200"],
                GOALS["plan200"],
                f"p50 {s['p50_ms']:.2f} ms (p99 {s['p99_ms']:.2f} ms)",
                s["p50_ms"] <= 6.0 and s["errors"] == 0,
                {**s, "room_order_len": plan_rooms, **common},
            )
        )
        s = _latency(_load(srv, "/affordance", aff_big, requests=30, warmup=2, budget_s=15))
        rows.append(
            Row(
                WHAT["aff10k"],
                GOALS["aff10k"],
                f"p50 {s['p50_ms']:.1f} ms (p99 {s['p99_ms']:.1f} ms)",
                s["p50_ms"] <= 60.0 and s["errors"] == 0,
                {**s, "nodes": len(big["nodes"]), "body_bytes": aff_big.stat().st_size, **common},
            )
        )
        rows.append(_ratio_row("ratio200", srv, aff_small, small, rounds=6, per_round=50))
        rows.append(_ratio_row("ratio10k", srv, aff_big, big, rounds=3, per_round=6))
        r = _load(srv, "/affordance", aff_small, requests=4000, concurrency=8, warmup=5, budget_s=8)
        s = _latency(r)
        rps = s["requests"] / r["wall_s"]
        rows.append(
            Row(
                WHAT["throughput"],
                GOALS["throughput"],
                f"{rps:.0f} req/s, {r['errors']} errors",
                rps >= 300 and r["errors"] == 0,
                {
                    **s,
                    "req_per_s": rps,
                    "ok": int(r["statuses"].get("200", 0)),
                    "statuses": r["statuses"],
                    "wall_s": r["wall_s"],
                    **common,
                },
            )
        )
        hwm, rss = srv.peak_rss_bytes() / 1e6, srv.rss_bytes() / 1e6
        rows.append(
            Row(
                WHAT["rss"],
                GOALS["rss"],
                f"{hwm:.0f} MB",
                hwm <= 450,
                {"vm_hwm_mb": hwm, "vm_rss_mb": rss, **common},
            )
        )
    for _ in range(max(0, cold_starts - 1)):
        with LiveServer(env, args) as srv:
            colds.append(srv.cold_start_s)
    cold = sorted(colds)[len(colds) // 2]
    rows.append(
        Row(
            WHAT["cold"],
            GOALS["cold"],
            f"{cold:.2f} s (median of {len(colds)}, max {max(colds):.2f} s)",
            cold <= 4.0,
            {"median_s": cold, "runs_s": colds, **common},
        )
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description="Run the HTTP benchmarks and print their rows.")
    p.add_argument("--threads", type=int, default=None, help="CECI_TORCH_THREADS for the server")
    p.add_argument("--cold-starts", type=int, default=3)
    args = p.parse_args(argv)
    import torch

    torch.set_num_threads(args.threads or 1)  # the reference GCN's threads, as the server's
    env = {"CECI_TORCH_THREADS": str(args.threads)} if args.threads else None
    for row in run(args.cold_starts, env):
        print(f"{row.what}: {row.measured} (goal {row.goal}, met={row.met})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
