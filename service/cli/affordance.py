"""`ceci affordance GRAPH.json`: per-object affordances as a table, JSON or an annotated copy;
the reasons of `--explain` as text."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from typing import Any

from service.cli.common import (
    add_command,
    add_model_path,
    input_errors,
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
  ceci affordance examples/office_floor.json --no-labels --explain

With --out, each object of the Spark-DSG copy gets metadata["affordance"] = {name: p}.
"""


def register(subparsers: Any) -> None:
    p = add_command(
        subparsers,
        "affordance",
        help="estimate per-object affordances for a scene graph",
        description="Print each object's affordance distribution, most probable first, and its "
        "success probabilities P(affords a).",
        examples=EPILOG,
        func=run,
    )
    p.add_argument("graph", metavar="GRAPH.json", help="scene graph JSON file (see --format)")
    p.add_argument("--json", action="store_true", help="print the POST /affordance JSON body")
    add_label_args(p)
    add_format_args(p)
    add_model_path(p)


def add_label_args(p: argparse.ArgumentParser) -> None:
    """`--no-labels` and `--explain` (shared with `ceci plan`)."""
    help_labels = "context only, as in the paper (default: labels are evidence too)"
    p.add_argument("--no-labels", dest="use_labels", action="store_false", help=help_labels)
    help_explain = "list the context objects that change each estimate most (leave-one-out)"
    p.add_argument("--explain", action="store_true", help=help_explain)


def top_reasons(explanation: dict[str, Any], affordance: str, limit: int) -> list[dict[str, Any]]:
    """The `limit` reasons that change `affordance` most (by |effect|, at least 0.0005)."""
    reasons = [r for r in explanation["reasons"] if abs(r["effect"].get(affordance, 0.0)) >= 5e-4]
    return sorted(reasons, key=lambda r: -abs(r["effect"][affordance]))[:limit]


def format_reasons(node: dict[str, Any], affordance: str | None = None, limit: int = 3) -> str:
    """`why dragged: +0.12 desk_1 (desk), -0.03 tv_1 (tv)` for the node's `affordance` (default:
    its most probable), from its `explanation`; "" without one."""
    explanation = node.get("explanation")
    if not explanation:
        return ""
    aff = affordance or max(node["affordances"].items(), key=lambda kv: kv[1])[0]
    parts = []
    for r in top_reasons(explanation, aff, limit):
        same = f", {r['same']} more alike" if r.get("same") else ""
        parts.append(f"{r['effect'][aff]:+.3f} {r['node']} ({r['label']}{same})")
    label = explanation.get("label_effect")
    if label is not None:
        parts.insert(0, f"{label.get(aff, 0.0):+.3f} its label")
    return f"why {aff}: " + (", ".join(parts) if parts else "no context object changes it")


def reason_lines(plan: Mapping[str, Any], limit: int = 2) -> dict[str, str]:
    """Target id → its top reasons for the task's affordance, one per line (`+0.17 tv_1`)."""
    aff = str(plan["task"]["affordance"])
    nodes = {str(n["id"]): n for n in plan.get("affordances", [])}
    out: dict[str, str] = {}
    for t in plan["targets"]:
        explanation = nodes.get(str(t["id"]), {}).get("explanation")
        if not explanation:
            continue
        lines = [
            f"{r['effect'][aff]:+.2f} {r['label']}" for r in top_reasons(explanation, aff, limit)
        ]
        label = explanation.get("label_effect")
        if label is not None and abs(label.get(aff, 0.0)) >= 5e-3:
            lines.insert(0, f"{label[aff]:+.2f} label")
        if lines:
            out[str(t["id"])] = "\n".join(lines[:limit])
    return out


def _row(node: dict[str, Any], room: str, with_source: bool) -> tuple[str, ...]:
    order = sorted(node["affordances"].items(), key=lambda kv: -kv[1])
    success = node.get("success", {})
    source = (node.get("source", "-"),) if with_source else ()
    distribution = "  ".join(f"{a} {p:.2f}" for a, p in order)
    affords = "  ".join(f"{a} {success[a]:.2f}" for a, _ in order if a in success)
    return (node["id"], node["label"], room, node["category"], *source, distribution, affords)


def format_table(body: dict[str, Any], rooms: dict[str, str | None]) -> str:
    """A fixed-width table of the objects, with a `why` line under each explained one."""
    with_source = any("source" in n for n in body["nodes"])
    source = ("source",) if with_source else ()
    header = ("id", "label", "room", "category", *source, "distribution", "P(affords)")
    rows = [_row(n, rooms.get(n["id"]) or "-", with_source) for n in body["nodes"]]
    cols = len(header) - 1
    widths = [max(len(str(r[i])) for r in [header, *rows]) for i in range(cols)]
    lines = []
    for i, row in enumerate([header, *rows]):
        lines.append(
            "  ".join(str(cell).ljust(w) for cell, w in zip(row[:cols], widths, strict=True))
            + "  "
            + str(row[cols])
        )
        why = format_reasons(body["nodes"][i - 1]) if i else ""
        if why:
            lines.append("    " + why)
    model = body["model"]
    lines.append(
        f"{len(rows)} object(s); model {model['name']} v{model['version']} "
        f"(sha256 {model['sha256'][:12]})"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from model.graph.errors import SceneGraphError
    from service.pipeline import affordance_body

    source = read_graph_input(args.graph, args.format, args.labelspace)
    check_out(source, args.out)
    predictor = load_predictor(args.model_path)
    graph = source.graph
    with input_errors(SceneGraphError):  # a graph over the explanation bound
        body = affordance_body(graph, predictor, args.use_labels, args.explain)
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
