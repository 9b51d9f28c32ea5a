"""What the Prometheus metrics cost: the p50 of a 200-node POST /affordance with CECI_METRICS on
against the same app with it off, measured in the same run.

`python -m bench.metrics_bench [--requests N] [--budget-s S]` drives the two ASGI apps in-process
(no sockets: what is timed is the whole request through the app, the real model included),
one request to each in turn, the order swapped every round, so that drift on a shared machine
hits both alike. It prints one JSON object: per app the p50, p25 and p75 of the wall time per
request in µs, the ratio of the p50s, and the median of the per-round differences (on − off). The metrics' per-request work is the counter and the
histogram in `MetricsMiddleware` and the graph-size histogram in the route.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
import time
from typing import Any

from bench.common import Row, building_json, percentile
from bench.middleware_overhead import _call, _quiet_logs
from model.nn.predictor import Predictor
from model.paths import DEFAULT_CHECKPOINT

WHAT = "metrics overhead: p50 of a 200-node POST /affordance, metrics on vs off"
GOAL = "<= 5% slower"
GOAL_RATIO = 1.05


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


async def _measure(requests: int, budget_s: float) -> dict[str, Any]:
    apps = _apps()
    _quiet_logs()
    body = json.dumps({"graph": building_json(200, seed=1)}).encode()
    headers = [(b"content-type", b"application/json")]
    for name, app in apps.items():  # warm-up, and a check that the request succeeds
        for _ in range(30):
            status = await _call(app, "POST", "/affordance", body, headers)
            if status != 200:
                raise RuntimeError(f"{name}: status {status}")
    samples: dict[str, list[float]] = {name: [] for name in apps}
    order = list(apps)
    deadline = time.perf_counter() + budget_s
    done = 0
    while done < requests and time.perf_counter() < deadline:
        for name in order:
            t0 = time.perf_counter()
            await _call(apps[name], "POST", "/affordance", body, headers)
            samples[name].append((time.perf_counter() - t0) * 1e6)
        order.reverse()
        done += 1
    stats = {
        name: {
            "p50_us": percentile(v, 50),
            "p25_us": percentile(v, 25),
            "p75_us": percentile(v, 75),
            "requests": len(v),
        }
        for name, v in samples.items()
    }
    on, off = stats["metrics_on"]["p50_us"], stats["metrics_off"]["p50_us"]
    # Paired: the two requests of one round ran back to back, under the same load.
    paired = [a - b for a, b in zip(samples["metrics_on"], samples["metrics_off"], strict=True)]
    return {
        "apps": stats,
        "ratio_p50": on / off,
        "overhead_p50_us": on - off,
        "paired_median_difference_us": percentile(paired, 50),
    }


def measure(requests: int = 600, budget_s: float = 60.0) -> dict[str, Any]:
    return asyncio.run(_measure(requests, budget_s))


def run(requests: int = 600, budget_s: float = 60.0) -> list[Row]:
    """The bench row."""
    res = measure(requests, budget_s)
    ratio = res["ratio_p50"]
    on, off = res["apps"]["metrics_on"]["p50_us"], res["apps"]["metrics_off"]["p50_us"]
    measured = f"{(ratio - 1) * 100:+.1f}% ({on / 1e3:.2f} ms vs {off / 1e3:.2f} ms p50)"
    return [Row(WHAT, GOAL, measured, ratio <= GOAL_RATIO, res)]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--requests", type=int, default=600, help="requests to each app")
    p.add_argument("--budget-s", type=float, default=60.0)
    args = p.parse_args(argv)
    json.dump(measure(args.requests, args.budget_s), sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
