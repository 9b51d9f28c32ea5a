"""`ceci import`: convert a graph in an importable format of `model.interop.formats` to ours."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from model.files import write_atomic
from model.graph.document import limit_problems
from model.graph.errors import GraphTooLargeError
from model.graph.scene_graph import SceneGraph, SceneGraphError
from model.interop import formats
from model.interop.extras import MissingExtraError
from model.interop.mp3d import Mp3dImportConfig
from model.taxonomy.raw_mapping import RawMapping, RawMappingError, load_raw_mapping
from service.cli.common import (
    NON_NEGATIVE_FLOAT,
    CliError,
    add_command,
    add_mapping,
    add_options,
    check_written,
    input_errors,
    prepare_output,
    read_json,
    terminal_safe,
)
from service.cli.graph_input import add_labelspace_arg, cli_label_space, cli_limits, problem_lines

EXAMPLE = (
    "Example:\n"
    "  ceci import --from mp3d ../shared/data/mp3d/example_mp3d_scene.house --out graph.json\n"
    "  ceci import --from spark-dsg hydra_dsg.json --out graph.json"
)


def register(subparsers: Any) -> None:
    parser = add_command(
        subparsers,
        "import",
        help="convert a Matterport3D .house, Spark-DSG JSON or node-link JSON to a scene graph",
        description="Convert another scene-graph format to ceci's scene-graph JSON and print "
        "what was converted. mp3d and spark-dsg need the extra 'ceci-planner[hydra]'.",
        examples=EXAMPLE,
        func=run,
    )
    parser.add_argument(
        "--from",
        dest="source_format",
        choices=[f.cli_name for f in formats.importable()],
        required=True,
        help="the input's format",
    )
    parser.add_argument("input", type=Path, metavar="FILE", help="the file to convert")
    help_out = "where to write the graph JSON"
    parser.add_argument("--out", type=Path, required=True, metavar="JSON", help=help_out)
    add_mapping(parser)
    add_labelspace_arg(parser)
    tolerance = Mp3dImportConfig().adjacency_tolerance_m
    text = "mp3d: largest gap between adjacent room boxes"
    add_options(parser, ("--adjacency-tolerance", NON_NEGATIVE_FLOAT, tolerance, "METRES", text))
    help_labels = "mp3d: label every room 'room' (default: its region type)"
    parser.add_argument(
        "--no-room-labels", dest="room_labels", action="store_false", help=help_labels
    )


def run(args: argparse.Namespace) -> int:
    out = prepare_output(args.out)  # before the work: not a folder, writable
    source_format = formats.get(args.source_format)
    with input_errors(MissingExtraError, RawMappingError, *source_format.errors):
        mapping = load_raw_mapping(args.mapping) if args.mapping else None
        try:
            graph = _convert(args, source_format, mapping)
        except (OSError, UnicodeDecodeError) as exc:
            raise CliError(f"{args.input}: {exc}") from exc
        except SceneGraphError as exc:
            raise CliError(f"{args.input}: not a valid scene graph:\n{problem_lines(exc)}") from exc
    _check_limits(args.input, graph)
    summary = source_format.summary(graph)
    started = time.time()
    write_atomic(out, json.dumps(graph.to_dict(), indent=2) + "\n")  # old file or new, whole
    check_written(out, started)
    print(terminal_safe(f"wrote {out}: " + ", ".join(f"{k} {v}" for k, v in summary.items())))
    for warning in graph.metadata.get("import_warnings", []):
        print(terminal_safe(f"warning: {warning}"))
    return 0


def _check_limits(source: Path, graph: SceneGraph) -> None:
    """CliError unless the service would accept `graph`."""
    limits = cli_limits()
    if len(graph.nodes) > limits.max_nodes:
        raise CliError(f"{source}: {GraphTooLargeError(len(graph.nodes), limits.max_nodes)}")
    problems = limit_problems(graph.nodes, limits)
    if problems:
        exc = SceneGraphError(problems)
        raise CliError(
            f"{source}: the converted graph is over the service's limits:\n{problem_lines(exc)}"
        )


def _convert(
    args: argparse.Namespace, source_format: formats.GraphFormat, mapping: RawMapping | None
) -> SceneGraph:
    """The input as our graph; the mp3d flags go to every format, read by those that know them."""
    assert source_format.load is not None  # `--from` offers importable formats only
    options = formats.ImportOptions(
        mapping,
        {"adjacency_tolerance_m": args.adjacency_tolerance, "room_labels": args.room_labels},
        cli_label_space(args.labelspace),
    )
    source = read_json(args.input) if source_format.reads_json else args.input
    return source_format.load(source, options)
