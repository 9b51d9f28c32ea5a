"""A plain Python client for the ceci-planner sidecar: post a graph and a task, print the plan.

    ceci serve &                      # or: docker run -p 127.0.0.1:8000:8000 ceci-planner
    python examples/client.py examples/office_floor.json "fetch a chair to drag" --start corridor
    python examples/client.py examples/office_floor.json "a cup for hot tea" --start 0,0,0

Needs only httpx. Exits 1 with the server's error message when the request is refused.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import httpx


def start_field(text: str) -> dict[str, Any]:
    """`x,y,z` → {"position": [x, y, z]}; anything else → {"node": text}."""
    parts = text.split(",")
    if len(parts) == 3:
        try:
            return {"position": [float(v) for v in parts]}
        except ValueError:
            pass
    return {"node": text}


class PlanRefused(Exception):
    """The service answered with an error; the message lists each problem and where it is."""


def request_plan(
    client: httpx.Client, graph: dict[str, Any], task: str, start: str
) -> dict[str, Any]:
    """POST /plan and return the plan. Raises PlanRefused with the service's error details."""
    body = {"graph": graph, "task": task, "start": start_field(start)}
    resp = client.post("/plan", json=body, headers={"X-Request-ID": "example-client"})
    if resp.status_code != 200:
        problems = [
            f"{'.'.join(str(p) for p in item.get('loc', []))}: {item.get('msg')}"
            for item in resp.json().get("detail", [])
        ]
        raise PlanRefused(f"HTTP {resp.status_code}: " + "; ".join(problems))
    plan: dict[str, Any] = resp.json()
    return plan


def print_plan(plan: dict[str, Any]) -> None:
    task = plan["task"]
    aff = task["affordance"]
    print(f"task: {task['category']} → {aff}")
    print("targets:")
    for i, t in enumerate(plan["targets"], 1):
        print(
            f"  {i}. {t['id']:<10} in {t['room']:<14} p({aff})={t['probability']:.2f}  "
            f"travel={t['travel_cost']:.1f}  score={t['score']:.3f}"
        )
    print("room order:")
    for i, r in enumerate(plan["room_order"], 1):
        print(f"  {i}. {r['room']:<14} p={r['probability']:.2f}  arrive at {r['arrival_cost']:.1f}")
    print(
        f"expected cost {plan['expected_cost']:.1f}, "
        f"success probability {plan['success_probability']:.2f}"
    )
    for w in plan["warnings"]:
        print(f"warning: {w}")


def main() -> int:
    parser = argparse.ArgumentParser(description="Ask a ceci-planner sidecar for a plan.")
    parser.add_argument("graph", type=Path, help="scene graph JSON file")
    parser.add_argument("task", help='free text, e.g. "fetch a chair to drag"')
    parser.add_argument("--start", required=True, help="room id or x,y,z")
    parser.add_argument("--url", default="http://127.0.0.1:8000", help="service base URL")
    args = parser.parse_args()

    graph = json.loads(args.graph.read_text(encoding="utf-8"))
    with httpx.Client(base_url=args.url, timeout=30.0) as client:
        try:
            plan = request_plan(client, graph, args.task, args.start)
        except PlanRefused as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
    print_plan(plan)
    return 0


if __name__ == "__main__":
    sys.exit(main())
