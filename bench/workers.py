"""`ceci serve` with 1 and with N worker processes (CECI_WORKERS): throughput and memory.

`python -m bench.workers [--workers N] [--repeats R] [--seconds S]` starts the server once per
worker count and repeat, alternating (1, N, 1, N, ...), so that drift on a shared machine hits
both alike. Each run waits until every worker has logged "model loaded", then loads it the way
`bench.http_latency`'s throughput row does: `bench.http_client` in its own process, 8 threads on
keep-alive connections, POSTing one 200-node /affordance body for S seconds. Memory is read from
/proc for the supervisor and all its descendants after the load: the sum of VmRSS, of VmHWM
(peak RSS) and of Pss (RSS with each shared page divided among the processes that map it), and
the CPU time all of them used during the load, per request (steadier than the rate on a busy
machine).
It prints one JSON object: the runs and, per worker count, their medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import DEFAULT_CHECKPOINT, REPO_ROOT, building_json, percentile
from bench.live_server import free_port, proc_status_kb

CONCURRENCY = 8
START_TIMEOUT_S = 120.0


def _descendants(pid: int) -> list[int]:
    """`pid` and every process below it (from /proc/<pid>/task/*/children)."""
    found, stack = [], [pid]
    while stack:
        p = stack.pop()
        found.append(p)
        try:
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children", encoding="ascii") as f:
                    stack.extend(int(c) for c in f.read().split())
        except OSError:
            continue
    return found


def _pss_kb(pid: int) -> int:
    with open(f"/proc/{pid}/smaps_rollup", encoding="ascii") as f:
        for line in f:
            if line.startswith("Pss:"):
                return int(line.split()[1])
    raise LookupError(f"/proc/{pid}/smaps_rollup has no Pss")


def _cpu_s(root: int) -> float:
    """User + system CPU seconds used so far by `root` and its descendants (their threads too)."""
    total = 0
    for pid in _descendants(root):
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])
    return total / os.sysconf("SC_CLK_TCK")


def _memory_mb(root: int) -> dict[str, Any]:
    pids = _descendants(root)
    per = {p: proc_status_kb(p, "VmRSS") for p in pids}
    return {
        "processes": len(pids),
        "rss_mb": sum(per.values()) * 1024 / 1e6,
        "hwm_mb": sum(proc_status_kb(p, "VmHWM") for p in pids) * 1024 / 1e6,
        "pss_mb": sum(_pss_kb(p) for p in pids) * 1024 / 1e6,
        "rss_each_mb": sorted(round(v * 1024 / 1e6, 1) for v in per.values()),
    }


def _wait_ready(proc: subprocess.Popen[bytes], log: Path, workers: int) -> float:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < START_TIMEOUT_S:
        if proc.poll() is not None:
            raise RuntimeError(f"ceci serve exited {proc.returncode}: {log.read_text()[-2000:]}")
        if log.read_text(errors="replace").count('"model loaded"') >= workers:
            return time.perf_counter() - t0
        time.sleep(0.1)
    raise RuntimeError(f"not ready in {START_TIMEOUT_S:.0f} s: {log.read_text()[-2000:]}")


def run_once(workers: int, body: Path, seconds: float, work: Path) -> dict[str, Any]:
    """Start `ceci serve` with `workers` processes, load it, measure, stop it."""
    port = free_port()
    log = work / f"serve-{workers}-{port}.log"
    env = {**os.environ, "CECI_WORKERS": str(workers), "CECI_LOG_LEVEL": "info"}
    cmd = [sys.executable, "-m", "service.cli.main", "serve", "--port", str(port)]
    cmd += ["--model-path", str(DEFAULT_CHECKPOINT)]
    with open(log, "wb") as out:
        proc = subprocess.Popen(cmd, cwd=REPO_ROOT, env=env, stdout=out, stderr=out)
    try:
        ready_s = _wait_ready(proc, log, workers)
        client = [sys.executable, "-m", "bench.http_client", "--port", str(port)]
        client += ["--path", "/affordance", "--body", str(body), "--requests", "1000000"]
        client += ["--concurrency", str(CONCURRENCY), "--warmup", "5"]
        client += ["--budget-s", str(seconds)]
        cpu0 = _cpu_s(proc.pid)
        done = subprocess.run(
            client, cwd=REPO_ROOT, capture_output=True, timeout=seconds + 120, check=True
        )
        result = json.loads(done.stdout)
        cpu_s = _cpu_s(proc.pid) - cpu0
        memory = _memory_mb(proc.pid)
    finally:
        proc.terminate()
        code = proc.wait(timeout=60)
    lat = result["latencies_s"]
    return {
        "workers": workers,
        "ready_s": ready_s,
        "req_per_s": len(lat) / result["wall_s"],
        "requests": len(lat),
        "errors": result["errors"],
        "p50_ms": percentile([x * 1e3 for x in lat], 50),
        # warm-up requests included, as in bench.http_latency
        "server_cpu_ms_per_request": cpu_s * 1e3 / (len(lat) + 5 * CONCURRENCY),
        "exit_code": code,
        **memory,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seconds", type=float, default=8.0)
    args = p.parse_args(argv)
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="ceci-workers-") as tmp:
        work = Path(tmp)
        body = work / "aff200.json"
        body.write_text(json.dumps({"graph": building_json(200, seed=1)}), encoding="utf-8")
        for _ in range(args.repeats):
            for workers in (1, args.workers):
                runs.append(run_once(workers, body, args.seconds, work))
                print(json.dumps(runs[-1]), file=sys.stderr)
    keys = ("req_per_s", "p50_ms", "server_cpu_ms_per_request", "rss_mb", "pss_mb", "ready_s")
    medians = {
        str(w): {k: statistics.median(r[k] for r in runs if r["workers"] == w) for k in keys}
        for w in (1, args.workers)
    }
    json.dump({"medians": medians, "runs": runs}, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
