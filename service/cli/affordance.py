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
        description="Print each object's affordance distribution and its success "
        "probabilities P(affords a) (objects whose class has an affordance category, in input "
        "order; the distribution most probable first, the success probabilities in the same "
        "order).",
        examples=EPILOG,
        func=run,
    )
    p.add_argument("graph", metavar="GRAPH.json", help="scene graph JSON file (see --format)")
    p.add_argument("--json", action="store_true", help="print the POST /affordance JSON body")
    add_format_args(p)
    add_model_path(p)


def _row(node: dict[str, Any], room: str) -> tuple[str, ...]:
    order = sorted(node["affordances"].items(), key=lambda kv: -kv[1])
    success = node.get("success", {})
    return (
        node["id"],
        node["label"],
        room,
        node["category"],
        "  ".join(f"{a} {p:.2f}" for a, p in order),
        "  ".join(f"{a} {success[a]:.2f}" for a, _ in order if a in success),
    )


def format_table(body: dict[str, Any], rooms: dict[str, str | None]) -> str:
    """A fixed-width table: id, label, room, category, the distribution (best first) and the
    success probabilities P(affords a), in the same order."""
    header = ("id", "label", "room", "category", "distribution", "P(affords)")
    rows = [_row(n, rooms.get(n["id"]) or "-") for n in body["nodes"]]
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(5)]
    lines = [
        "  ".join(str(cell).ljust(w) for cell, w in zip(row[:5], widths, strict=True))
        + "  "
        + str(row[5])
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
        print(f"wrote {written}: affordances of {len(body['nodes'])} object(s)", file=sys.stderr)
    if args.json:
        print(json.dumps(body, indent=2))
    else:
        rooms = {n["id"]: graph.room_of(n["id"]) for n in body["nodes"]}
        print(format_table(body, rooms))
        print_warnings(body["warnings"])
    return 0
