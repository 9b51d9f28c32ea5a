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

TASK is free text (GET /taxonomy lists the phrases) or CATEGORY:AFFORDANCE.
--visited and --excluded take one or more comma-separated ids and may be repeated
(so an id that contains a comma can only be given through POST /plan).
Travel costs are in metres (hops when the graph has no positions).
With --out, the Spark-DSG copy gets metadata["affordance"] on the task category's objects and the
plan (the --json body without `affordances`) under the graph metadata key "plan".
--no-labels: context-only estimates (the paper's); --explain: each target's top reasons (the
context objects whose deletion would change its probability most), also drawn with --png.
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
    p.add_argument(
        "task",
        metavar="TASK",
        help='e.g. "fetch a chair to drag", chair:dragged or towel:wet_surface',
    )
    p.add_argument(
        "--start",
        required=True,
        metavar="ROOM_ID|x,y,z",
        help="a room or place id of the graph, or a position x,y,z in metres",
    )
    p.add_argument(
        "--max-targets",
        type=POSITIVE_INT,
        default=defaults.max_targets,
        metavar="N",
        help="target objects to return, at least 1 (default: %(default)s)",
    )
    p.add_argument(
        "--min-probability",
        type=PROBABILITY,
        default=defaults.min_probability,
        metavar="P",
        help="ignore candidates whose probability of the task's affordance is below P, "
        "in [0, 1] (default: %(default)s)",
    )
    p.add_argument(
        "--cost-weight",
        type=NON_NEGATIVE_FLOAT,
        default=defaults.cost_weight,
        metavar="W",
        help="score = p / (1 + W·travel cost), W per metre; 0 ranks by probability alone "
        "(default: %(default)s: an object 10 m away scores half its p)",
    )
    p.add_argument(
        "--visited",
        type=comma_list,
        action="append",
        default=[],
        metavar="ROOM_ID[,ROOM_ID...]",
        help="rooms already searched without success; repeatable (default: none)",
    )
    p.add_argument(
        "--excluded",
        type=comma_list,
        action="append",
        default=[],
        metavar="ID[,ID...]",
        help="objects (or places, rooms) not to target, e.g. ones already tried; repeatable "
        "(default: none)",
    )
    p.add_argument(
        "--observed-only",
        action="store_true",
        help="order only rooms where a candidate has been observed (default: also rooms with "
        "none, by the model's room-level expectation)",
    )
    p.add_argument(
        "--objective",
        choices=[o.value for o in Objective],
        default=defaults.objective.value,
        help="what the room order minimizes: if_found, the expected travel until success given "
        "that a room holds a suitable object; expected, the unconditional expectation, whole "
        "tour counted when none does (default: %(default)s)",
    )
    p.add_argument("--json", action="store_true", help="print the POST /plan JSON body")
    add_label_args(p)
    p.add_argument(
        "--png", metavar="FILE", default=None, help="also draw the plan to FILE (default: no)"
    )
    add_format_args(p)
    add_model_path(p)


def parse_start(text: str, limits: GraphLimits | None = None) -> tuple[float, float, float] | str:
    """`x,y,z` → a position (finite, and within the coordinate limit when given); anything else
    is a node id."""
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
    widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
    return [
        "  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
        for r in [header, *rows]
    ]


def format_plan(body: dict[str, Any], start: str) -> str:
    """Readable report: the task, ranked targets, room order and totals."""
    task = body["task"]
    aff = task["affordance"]
    text = f' ("{task["text"]}")' if task.get("text") else ""
    lines = [f"task: {task['category']} → {aff}{text}", f"start: {start}", "", "targets:"]
    targets = [
        (
            str(i + 1),
            t["id"],
            t["room"] or "-",
            f"{t['probability']:.2f}",
            _cost(t["travel_cost"]),
            f"{t['score']:.3f}",
        )
        for i, t in enumerate(body["targets"])
    ]
    if targets:
        lines += _table(("#", "id", "room", f"p({aff})", "travel cost", "score"), targets)
        nodes = {n["id"]: n for n in body.get("affordances", [])}
        for t in body["targets"]:
            why = format_reasons(nodes.get(t["id"], {}), aff)
            if why:
                lines.append(f"  {t['id']}: {why}")
    else:
        lines.append("  (none)")
    lines += ["", "room order:"]
    rooms = [
        (
            str(i + 1),
            v["room"] or "-",
            f"{v['probability']:.2f}",
            _cost(v["arrival_cost"]),
            str(v.get("observed_candidates", "-")),
        )
        for i, v in enumerate(body["room_order"])
    ]
    if rooms:
        lines += _table(("#", "room", "p(room)", "arrival cost", "observed candidates"), rooms)
    else:
        lines.append("  (none)")
    lines += [
        "",
        f"expected cost: {_cost(body['expected_cost'])}   "
        f"if found: {_cost(body.get('expected_cost_if_found'))}   "
        f"success probability: {body['success_probability']:.2f}   method: {body['method']}"
        + (
            f"   room probabilities: {body['room_probabilities']}"
            if "room_probabilities" in body
            else ""
        ),
    ]
    if body.get("unreachable"):
        lines.append("unreachable: " + ", ".join(map(str, body["unreachable"])))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from model.graph.errors import SceneGraphError
    from planner import PlannerError, StartNode, StartPosition
    from service.pipeline import plan_body

    start_arg = parse_start(args.start, cli_limits())
    source = read_graph_input(args.graph, args.format)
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
        body = plan_body(
            graph,
            predictor,
            args.task,  # `name:affordance` pairs are read by the planner's parser
            start,
            options,
            args.use_labels,
            args.explain,
        )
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
