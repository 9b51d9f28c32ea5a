"""`ceci plan GRAPH.json TASK --start ROOM|x,y,z`: ranked targets and the room visit order."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

from model.graph.document import position_problem
from model.graph.types import GraphLimits
from planner import Objective, PlanOptions
from service.cli.affordance import add_label_args, format_reasons
from service.cli.common import (
    NON_NEGATIVE_FLOAT,
    POSITIVE_INT,
    PROBABILITY,
    CliError,
    CliFailure,
    add_command,
    add_model_path,
    add_options,
    check_written,
    comma_list,
    input_errors,
    load_predictor,
    prepare_output,
    print_warnings,
    terminal_safe,
)
from service.cli.graph_input import (
    add_format_args,
    check_out,
    cli_limits,
    read_graph_input,
    write_annotated,
)

EPILOG = """\
Examples:
  ceci plan examples/office_floor.json "fetch a chair to drag" --start corridor
  ceci plan examples/office_floor.json "a cup for hot tea" --start 0,0,0 --png plan.png
  ceci plan examples/office_floor.json chair:stepped --start office --json
  ceci plan examples/office_floor.json "fetch a chair to drag" --start office \
      --visited office --excluded chair_1,chair_2
  ceci plan --format spark-dsg examples/hydra_office_floor.json "a cup for hot tea" \
      --start "R(0)" --out annotated.json
  ceci plan examples/office_floor.json "fetch a chair to drag" --start corridor --explain \
      --png plan.png

TASK is free text (GET /taxonomy lists the phrases) or CATEGORY:AFFORDANCE. Travel costs are in
metres (hops when the graph has no positions). With --out, the Spark-DSG copy also gets the plan
under the graph metadata key "plan".
"""


def register(subparsers: Any) -> None:
    defaults = PlanOptions()
    p = add_command(
        subparsers,
        "plan",
        help="plan where to look for an object that affords a task",
        description="Estimate affordances, then rank the target objects and order the rooms "
        "to visit from the start.",
        examples=EPILOG,
        func=run,
    )
    p.add_argument("graph", metavar="GRAPH.json", help="scene graph JSON file (see --format)")
    p.add_argument("task", metavar="TASK", help='e.g. "fetch a chair to drag" or chair:dragged')
    help_start = "a room or place id, or a position x,y,z in metres"
    p.add_argument("--start", required=True, metavar="ROOM_ID|x,y,z", help=help_start)
    add_options(
        p,
        ("--max-targets", POSITIVE_INT, defaults.max_targets, "N", "targets, at least 1"),
        ("--min-probability", PROBABILITY, defaults.min_probability, "P", "min p, in [0, 1]"),
    )
    p.add_argument(
        "--cost-weight",
        type=NON_NEGATIVE_FLOAT,
        default=defaults.cost_weight,
        metavar="W",
        help="score = p / (1 + W·travel cost), W per metre; 0 ranks by probability alone "
        "(default: %(default)s: an object 10 m away scores half its p)",
    )
    for flag, metavar, text in (
        ("--visited", "ROOM_ID[,ROOM_ID...]", "rooms already searched"),
        ("--excluded", "ID[,ID...]", "objects (or places, rooms) not to target"),
    ):
        help_ids = f"{text}; comma-separated, repeatable (default: none)"
        p.add_argument(
            flag, type=comma_list, action="append", default=[], metavar=metavar, help=help_ids
        )
    help_observed = "order only rooms with an observed candidate (default: all rooms)"
    p.add_argument("--observed-only", action="store_true", help=help_observed)
    p.add_argument(
        "--objective",
        choices=[o.value for o in Objective],
        default=defaults.objective.value,
        help="the expected travel the room order minimizes: if_found, given success; expected, "
        "unconditional (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print the POST /plan JSON body")
    add_label_args(p)
    help_png = "also draw the plan to FILE (default: no)"
    p.add_argument("--png", metavar="FILE", default=None, help=help_png)
    add_format_args(p)
    add_model_path(p)


def parse_start(text: str, limits: GraphLimits | None = None) -> tuple[float, float, float] | str:
    """`x,y,z` → a checked position; anything else is a node id."""
    parts = text.split(",")
    if len(parts) == 3:
        try:
            xyz = tuple(float(v) for v in parts)
        except ValueError:
            return text
        if not all(math.isfinite(v) for v in xyz):
            raise CliError(f"--start {text!r}: coordinates must be finite numbers")
        problem = position_problem(xyz, limits) if limits is not None else None
        if problem is not None:
            raise CliError(f"--start {text!r}: {problem}")
        return (xyz[0], xyz[1], xyz[2])
    return text


def _cost(value: Any) -> str:
    return "-" if value is None else f"{float(value):.2f}"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    if not rows:
        return ["  (none)"]
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in [header, *rows]
    ]


def format_plan(body: dict[str, Any], start: str) -> str:
    """The task, ranked targets, room order and totals, as text."""
    task = body["task"]
    aff = task["affordance"]
    text = f' ("{task["text"]}")' if task.get("text") else ""
    lines = [f"task: {task['category']} → {aff}{text}", f"start: {start}", "", "targets:"]
    targets = [
        (
            str(i),
            t["id"],
            t["room"] or "-",
            _cost(t["probability"]),
            _cost(t["travel_cost"]),
            f"{t['score']:.3f}",
        )
        for i, t in enumerate(body["targets"], 1)
    ]
    lines += _table(("#", "id", "room", f"p({aff})", "travel cost", "score"), targets)
    nodes = {n["id"]: n for n in body.get("affordances", [])}
    for t in body["targets"]:
        why = format_reasons(nodes.get(t["id"], {}), aff)
        lines += [f"  {t['id']}: {why}"] if why else []
    rooms = [
        (
            str(i),
            v["room"] or "-",
            _cost(v["probability"]),
            _cost(v["arrival_cost"]),
            str(v.get("observed_candidates", "-")),
        )
        for i, v in enumerate(body["room_order"], 1)
    ]
    lines += ["", "room order:"]
    lines += _table(("#", "room", "p(room)", "arrival cost", "observed candidates"), rooms)
    extra = (
        f"   room probabilities: {body['room_probabilities']}"
        if "room_probabilities" in body
        else ""
    )
    lines += [
        "",
        f"expected cost: {_cost(body['expected_cost'])}   "
        f"if found: {_cost(body.get('expected_cost_if_found'))}   "
        f"success probability: {body['success_probability']:.2f}   method: {body['method']}{extra}",
    ]
    if body.get("unreachable"):
        lines.append("unreachable: " + ", ".join(map(str, body["unreachable"])))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from model.graph.errors import SceneGraphError
    from planner import PlannerError, StartNode, StartPosition
    from service.pipeline import plan_body

    start_arg = parse_start(args.start, cli_limits())
    source = read_graph_input(args.graph, args.format, args.labelspace)
    check_out(source, args.out)
    png = prepare_output(args.png) if args.png else None
    graph = source.graph
    predictor = load_predictor(args.model_path)
    start = (
        StartNode(node_id=start_arg)
        if isinstance(start_arg, str)
        else StartPosition(position=start_arg)
    )
    with input_errors(PlannerError, SceneGraphError):
        options = PlanOptions(
            max_targets=args.max_targets,
            min_probability=args.min_probability,
            cost_weight=args.cost_weight,
            visited=frozenset(i for ids in args.visited for i in ids),
            excluded=frozenset(i for ids in args.excluded for i in ids),
            include_unobserved=not args.observed_only,
            objective=Objective(args.objective),
        )
        body = plan_body(graph, predictor, args.task, start, options, args.use_labels, args.explain)
    if png is not None:
        from service.cli.plan_plot import PlotError, draw_plan

        started = time.time()
        try:
            draw_plan(graph, body, start_arg, png)
        except PlotError as exc:
            raise CliError(f"--png {args.png!r}: {exc}") from exc
        except OSError as exc:
            raise CliFailure(f"--png {args.png!r}: {exc.strerror or exc}") from exc
        check_written(png, started)
    if args.out is not None:
        plan = {k: v for k, v in body.items() if k != "affordances"}
        written = write_annotated(source, args.out, body["affordances"], plan)
        message = f"wrote {written}: plan and {len(body['affordances'])} object(s)"
        print(terminal_safe(message), file=sys.stderr)
    if args.json:
        print(json.dumps(body, indent=2))  # ASCII: json escapes every control character
    else:
        print(terminal_safe(format_plan(body, args.start)))
        if args.png:
            print(terminal_safe(f"wrote {args.png}"))
        print_warnings(body["warnings"])
    return 0
