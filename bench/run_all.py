"""`make bench`: run every benchmark, print one table (what, goal, measured, met?) and save JSON.

`python -m bench.run_all [--only PART,...] [--threads N] [--out bench/results.json]`. A part that
fails gives its rows marked "skipped: <reason>", so the table always has every row. `--threads`
sets torch's threads here and CECI_TORCH_THREADS for the server (default: $CECI_TORCH_THREADS,
else 1: on a shared 2-core machine a second OpenMP thread makes timings swing by 10x).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from bench.common import REPO_ROOT, RESULTS_PATH, Row, skipped

PARTS = (
    "model",
    "http",
    "planner",
    "missions",
    "inspection",
    "training",
    "viewer",
    "metrics",
    "explain",
    "event_loop",
)
DEFAULT_THREADS = 1

MODEL_ROWS = [
    (f"Predictor.predict ({m}), {n} nodes (vs one torch_geometric GCN-128 pass)", "<= 1x")
    for n in ("200", "10,000")
    for m in ("v2", "v1")
]
PLANNER_ROWS = [
    # (results key, what, goal in ms)
    ("exact_12_rooms_s", "planner: exact DP, 12 rooms", 50.0),
    ("heuristic_100_rooms_s", "planner: heuristic, 100 rooms", 20.0),
    ("heuristic_1000_rooms_s", "planner: heuristic, 1,000 rooms", 300.0),
]
TRAINING_WHAT = "training: one epoch of the HM3D train set"


def _in_subprocess(snippet: str, timeout_s: float) -> dict[str, Any] | None:
    """The JSON object a Python snippet prints last, run in a subprocess; None past `timeout_s`."""
    try:
        out = subprocess.run(
            [sys.executable, "-c", snippet],
            capture_output=True,
            timeout=timeout_s,
            check=True,
            cwd=REPO_ROOT,
        )
    except subprocess.TimeoutExpired:
        return None
    except subprocess.CalledProcessError as exc:
        raise RuntimeError(f"the subprocess failed: {exc.stderr.decode()[-500:]}") from exc
    result: dict[str, Any] = json.loads(out.stdout.decode().strip().splitlines()[-1])
    return result


PLANNER_TIMEOUT_S = 150.0
PLANNER_SNIPPET = "import json; from bench import planner_bench as b; print(json.dumps(b.run()))"


def planner_rows(threads: int) -> list[Row]:
    """`bench.planner_bench.run()` in a subprocess, bounded by PLANNER_TIMEOUT_S."""
    res = _in_subprocess(PLANNER_SNIPPET, PLANNER_TIMEOUT_S)
    if res is None:
        why = f"planner_bench.run() took over {PLANNER_TIMEOUT_S:.0f} s"
        return [skipped(what, f"<= {ms:g} ms", why) for _, what, ms in PLANNER_ROWS]
    rows = []
    for key, what, goal_ms in PLANNER_ROWS:
        if key not in res:
            rows.append(skipped(what, f"<= {goal_ms:g} ms", f"planner_bench gave no {key!r}"))
            continue
        ms = float(res[key]) * 1e3
        rows.append(
            Row(what, f"<= {goal_ms:g} ms", f"{ms:.2f} ms", ms <= goal_ms, {"median_ms": ms})
        )
    rows[-1].details["planner_bench"] = res  # every figure (gaps, savings), for the docs
    return rows


# The mission simulations, each `run()` in a subprocess under its own time limit (seconds).
SIMULATION_TIMEOUT_S = {"fetch_missions": 600.0, "fetch_inspection": 900.0}
SIMULATION_SNIPPET = (
    "import json; from bench import {module} as m\n"
    "try:\n    r = m.run()\nexcept FileNotFoundError as e:\n    r = {{'skipped': str(e)}}\n"
    "print(json.dumps(r))"
)


def simulation_rows(module: str, keys: tuple[str, ...], extra: tuple[str, ...] = ()) -> list[Row]:
    """`bench.<module>.run()` in a subprocess, bounded by its SIMULATION_TIMEOUT_S; its rows, the
    first with the run's `keys` (under "run") and its `extra` results."""
    import importlib

    sim = importlib.import_module(f"bench.{module}")
    timeout = SIMULATION_TIMEOUT_S[module]
    res = _in_subprocess(SIMULATION_SNIPPET.format(module=module), timeout)
    if res is None:
        why = f"{module}.run() took over {timeout:.0f} s"
        return [skipped(what, goal, why) for what, goal in sim.ROWS]
    if "skipped" in res:
        return [skipped(what, goal, res["skipped"]) for what, goal in sim.ROWS]
    found = [Row(*r) for r in sim.rows(res)]
    found[0].details |= {"run": {k: res[k] for k in keys}} | {k: res[k] for k in extra}
    return found


def mission_rows(threads: int) -> list[Row]:
    keys = ("model", "estimator", "previous", "scenes", "fractions", "draws", "seed", "layout")
    return simulation_rows("fetch_missions", keys, ("tasks", "left_out"))


def inspection_rows(threads: int) -> list[Row]:
    keys = ("model", "last", "named_share", "fractions", "draws", "inspection_draws", "seconds")
    return simulation_rows("fetch_inspection", keys)


def training_rows(threads: int) -> list[Row]:
    from model.data.dataset import DatasetConfig, build_dataset
    from model.data.dataset_cache import load_dataset
    from model.nn.config import ModelConfig, TrainConfig
    from model.paths import data_dir
    from model.taxonomy.taxonomy import load_taxonomy
    from model.training.gcn import train_gcn as train

    tax = load_taxonomy()
    cache = Path("artifacts") / "hm3d_dataset.npz"
    t0 = time.perf_counter()
    if cache.is_file():
        ds, source = load_dataset(cache, tax), str(cache)
    else:
        root = data_dir(None)
        if root is None or not (root / "hm3dsem").exists():
            return [skipped(TRAINING_WHAT, "report", "no data")]
        ds, source = build_dataset(root, DatasetConfig(), taxonomy=tax), f"built from {root}"
    load_s = time.perf_counter() - t0
    cfg = ModelConfig(num_labels=len(tax.input_labels), num_outputs=tax.num_outputs)
    tcfg = TrainConfig(epochs=1, patience=1, threads=threads or TrainConfig().threads)
    before = torch.get_num_threads()
    t0 = time.perf_counter()
    try:
        result = train(ds.train, ds.val, tax, cfg, tcfg)  # sets torch's thread count
    finally:
        wall = time.perf_counter() - t0
        torch.set_num_threads(before)
    rate = len(ds.train) / wall
    return [
        Row(
            TRAINING_WHAT,
            "report",
            f"{rate:.0f} graphs/s ({len(ds.train)} graphs in {wall:.1f} s)",
            None,
            {
                "graphs_per_s": rate,
                "train_graphs": len(ds.train),
                "val_graphs": len(ds.val),
                "epoch_wall_s": wall,
                "train_reported_wall_s": result.wall_s,
                "includes": "graph conversion, one training epoch, one validation pass",
                "dataset": source,
                "dataset_load_s": load_s,
                "torch_threads": tcfg.threads,
            },
        )
    ]


def _expected(part: str) -> list[tuple[str, str]]:
    """The rows a part produces, for marking them skipped when it fails."""
    from bench import (
        event_loop_probe,
        explain_bench,
        fetch_inspection,
        fetch_missions,
        http_latency,
        metrics_bench,
        viewer_bench,
    )

    return {
        "model": MODEL_ROWS,
        "http": [(http_latency.WHAT[k], g) for k, g in http_latency.GOALS.items()],
        "planner": [(what, f"<= {ms:g} ms") for _, what, ms in PLANNER_ROWS],
        "missions": fetch_missions.ROWS,
        "inspection": fetch_inspection.ROWS,
        "training": [(TRAINING_WHAT, "report")],
        "viewer": [(what, f"<= {ms:g} ms") for what, ms in viewer_bench.CASES.values()],
        "metrics": [(metrics_bench.WHAT, metrics_bench.GOAL)],
        "explain": explain_bench.ROWS,
        "event_loop": list(event_loop_probe.GOALS.items()),
    }[part]


def _guarded(part: str, fn: Callable[[int], list[Row]], threads: int) -> list[Row]:
    try:
        return fn(threads)
    except Exception as exc:  # a failing part must not hide the other rows
        why = f"error: {type(exc).__name__}: {str(exc).splitlines()[0][:160] if str(exc) else ''}"
        rows = [skipped(what, goal, why) for what, goal in _expected(part)]
        if rows:
            rows[0].details["traceback"] = traceback.format_exc()[-4000:]
        return rows


def format_table(rows: list[Row]) -> str:
    """The rows as a fixed-width text table."""
    header = ("what", "goal", "measured", "met?")
    cells = [header] + [
        (r.what, r.goal, r.measured, "-" if r.met is None else "yes" if r.met else "NO")
        for r in rows
    ]
    widths = [max(len(c[i]) for c in cells) for i in range(4)]
    lines = [" | ".join(c[i].ljust(widths[i]) for i in range(4)).rstrip() for c in cells]
    lines.insert(1, "-+-".join("-" * w for w in widths))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Run every ceci-planner benchmark.")
    p.add_argument("--only", default=",".join(PARTS), help=f"comma list of {', '.join(PARTS)}")
    env_threads = os.environ.get("CECI_TORCH_THREADS")
    p.add_argument(
        "--threads",
        type=int,
        default=int(env_threads) if env_threads and env_threads.isdigit() else DEFAULT_THREADS,
        help="torch intra-op threads, here and in the server (default: $CECI_TORCH_THREADS, "
        f"else {DEFAULT_THREADS})",
    )
    p.add_argument("--out", type=Path, default=RESULTS_PATH)
    args = p.parse_args(argv)
    parts = [s.strip() for s in args.only.split(",") if s.strip()]
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        p.error(f"unknown part(s) {unknown}; choose from {list(PARTS)}")
    if args.threads < 1:
        p.error("--threads must be >= 1")
    torch.set_num_threads(args.threads)
    started = time.perf_counter()
    threads = torch.get_num_threads()
    from bench import (
        event_loop_probe,
        explain_bench,
        http_latency,
        metrics_bench,
        model_forward,
        viewer_bench,
    )

    env = {"CECI_TORCH_THREADS": str(args.threads)}
    runners: dict[str, Callable[[int], list[Row]]] = {
        "model": lambda _: model_forward.run(),
        "http": lambda _: http_latency.run(env=env),
        "planner": planner_rows,
        "missions": mission_rows,
        "inspection": inspection_rows,
        "training": training_rows,
        "viewer": lambda _: viewer_bench.run(),
        "metrics": lambda _: metrics_bench.run(),
        "explain": explain_bench.run,
        "event_loop": lambda _: event_loop_probe.rows(event_loop_probe.run()),
    }
    rows: list[Row] = []
    timings: dict[str, float] = {}
    for part in PARTS:
        if part not in parts:
            continue
        t0 = time.perf_counter()
        rows += _guarded(part, runners[part], args.threads)
        timings[part] = time.perf_counter() - t0
    total = time.perf_counter() - started
    print(format_table(rows))
    met = [r.met for r in rows if r.met is not None]
    print(
        f"\n{sum(met)}/{len(met)} goals met; {total:.0f} s in total; torch "
        f"{torch.__version__}, {threads} thread(s)"
    )
    out = {
        "rows": [r.to_dict() for r in rows],
        "seconds": {**timings, "total": total},
        "machine": {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "torch_threads": threads,
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
        },
        "when": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"results written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
