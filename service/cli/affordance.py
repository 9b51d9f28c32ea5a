"""`ceci affordance GRAPH.json`: per-object affordance distributions, as a table or JSON, or written
into an annotated copy of a Spark-DSG graph (`--format spark-dsg ... --out FILE`)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from service.cli.common import (
    add_command,
    add_model_path,
    load_predictor,
    print_warnings,
    terminal_safe,
)
from service.cli.graph_input import (
    add_format_args,
    check_out,
    read_graph_input,
    write_annotated,
)

EPILOG = """\
Examples:
  ceci affordance examples/office_floor.json
  ceci affordance examples/office_floor.json --json > affordances.json
  ceci affordance --format spark-dsg examples/hydra_office_floor.json --out annotated.json

With --out, each object node of the Spark-DSG copy gets metadata["affordance"] = {name: p}.
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "affordance",
        help="estimate per-object affordances for a scene graph",
        description="Print each object's affordance distribution (objects whose class has an "
        "affordance category, in input order), most probable first.",
        examples=EPILOG,
        func=run,
    )
    p.add_argument("graph", metavar="GRAPH.json", help="scene graph JSON file (see --format)")
    p.add_argument("--json", action="store_true", help="print the POST /affordance JSON body")
    add_format_args(p)
    add_model_path(p)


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

    source = read_graph_input(args.graph, args.format)
    check_out(source, args.out)
    predictor = load_predictor(args.model_path)
    graph = source.graph
    body = affordance_body(graph, predictor)
    if args.out is not None:
        written = write_annotated(source, args.out, body["nodes"])
        message = f"wrote {written}: affordances of {len(body['nodes'])} object(s)"
        print(terminal_safe(message), file=sys.stderr)
    if args.json:
        print(json.dumps(body, indent=2))  # ASCII: json escapes every control character
    else:
        rooms = {n["id"]: graph.room_of(n["id"]) for n in body["nodes"]}
        print(terminal_safe(format_table(body, rooms)))
        print_warnings(body["warnings"])
    return 0
