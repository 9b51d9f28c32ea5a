"""`ceci affordance GRAPH.json`: per-object affordance distributions, as a table or JSON."""

from __future__ import annotations

import argparse
import json
from typing import Any

from service.commands.common import (
    CliError,
    add_model_path,
    fail,
    load_predictor,
    print_warnings,
    read_graph,
)

EPILOG = """\
Example:
  ceci affordance examples/office_floor.json
  ceci affordance examples/office_floor.json --json > affordances.json
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "affordance",
        help="estimate per-object affordances for a scene graph",
        description="Print each object's affordance distribution (objects whose class has an "
        "affordance category, in input order), most probable first.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("graph", metavar="GRAPH.json", help="scene graph JSON file")
    p.add_argument("--json", action="store_true", help="print the POST /affordance JSON body")
    add_model_path(p)
    p.set_defaults(func=run)


def format_table(body: dict[str, Any], rooms: dict[str, str | None]) -> str:
    """A fixed-width table: id, label, room, category and the distribution, best first."""
    header = ("id", "label", "room", "category", "affordances (most probable first)")
    rows = [
        (
            n["id"],
            n["label"],
            rooms.get(n["id"]) or "-",
            n["category"],
            "  ".join(
                f"{a} {p:.2f}" for a, p in sorted(n["affordances"].items(), key=lambda kv: -kv[1])
            ),
        )
        for n in body["nodes"]
    ]
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(4)]
    lines = [
        "  ".join(str(cell).ljust(w) for cell, w in zip(row[:4], widths, strict=True))
        + "  "
        + str(row[4])
        for row in [header, *rows]
    ]
    model = body["model"]
    lines.append(
        f"{len(rows)} object(s); model {model['name']} v{model['version']} "
        f"(sha256 {model['sha256'][:12]})"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from service.pipeline import affordance_body

    try:
        graph = read_graph(args.graph)
        predictor = load_predictor(args.model_path)
    except CliError as exc:
        return fail("affordance", exc)
    body = affordance_body(graph, predictor)
    if args.json:
        print(json.dumps(body, indent=2))
    else:
        rooms = {n["id"]: graph.room_of(n["id"]) for n in body["nodes"]}
        print(format_table(body, rooms))
        print_warnings(body["warnings"])
    return 0
