"""`ceci import`: convert a Matterport3D house, a Spark-DSG graph or node-link JSON to our graph JSON."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from model.graph.document import limit_problems
from model.graph.errors import GraphTooLargeError
from model.graph.node_link import NodeLinkError, from_node_link
from model.graph.scene_graph import Layer, SceneGraph, SceneGraphError
from model.interop.mp3d import Mp3dHouseError, Mp3dImportConfig, load_mp3d_house
from model.interop.spark_dsg import MissingExtraError, SparkDsgError, load_spark_dsg_json
from model.taxonomy.raw_mapping import RawMapping, RawMappingError, load_raw_mapping
from service.cli.common import (
    NON_NEGATIVE_FLOAT,
    CliError,
    add_command,
    add_mapping,
    check_written,
    input_errors,
    prepare_output,
    read_json,
    terminal_safe,
)
from service.cli.graph_input import cli_limits, problem_lines

FORMATS = ("mp3d", "spark-dsg", "node-link")
EXAMPLE = (
    "Example:\n"
    "  ceci import --from mp3d ../shared/data/mp3d/example_mp3d_scene.house --out graph.json\n"
    "  ceci import --from spark-dsg hydra_dsg.json --out graph.json"
)


def register(subparsers: Any) -> None:
    """Add the `import` sub-command."""
    parser = add_command(
        subparsers,
        "import",
        help="convert a Matterport3D .house, Spark-DSG JSON or node-link JSON to a scene graph",
        description=(
            "Convert another scene-graph format to ceci's scene-graph JSON (SceneGraph.to_dict) "
            "and print what was converted. mp3d and spark-dsg need the extra "
            "'ceci-planner[hydra]'."
        ),
        examples=EXAMPLE,
        func=run,
    )
    parser.add_argument(
        "--from",
        dest="source_format",
        choices=FORMATS,
        required=True,
        help="the input's format",
    )
    parser.add_argument("input", type=Path, metavar="FILE", help="the file to convert")
    parser.add_argument(
        "--out", type=Path, required=True, metavar="JSON", help="where to write the graph JSON"
    )
    add_mapping(parser)
    parser.add_argument(
        "--adjacency-tolerance",
        type=NON_NEGATIVE_FLOAT,
        default=Mp3dImportConfig().adjacency_tolerance_m,
        metavar="METRES",
        help="mp3d: largest gap between two room boxes on one level that still makes them "
        "adjacent, in metres (default: %(default)s)",
    )
    parser.add_argument(
        "--no-room-labels",
        dest="room_labels",
        action="store_false",
        help="mp3d: label every room 'room' (default: its region type, kitchen, bathroom, ..., "
        "which the model reads as the room type)",
    )


def run(args: argparse.Namespace) -> int:
    """Convert, check the graph against the service's limits, write `--out`, print counts."""
    out = prepare_output(args.out)  # before the work: not a folder, writable
    with input_errors(
        MissingExtraError,
        SparkDsgError,
        Mp3dHouseError,
        NodeLinkError,
        RawMappingError,
    ):
        mapping = load_raw_mapping(args.mapping) if args.mapping else None
        try:
            graph, summary = _convert(args, mapping)
        except (OSError, UnicodeDecodeError) as exc:
            raise CliError(f"{args.input}: {exc}") from exc
        except SceneGraphError as exc:
            raise CliError(f"{args.input}: not a valid scene graph:\n{problem_lines(exc)}") from exc
    _check_limits(args.input, graph)
    started = time.time()
    out.write_text(json.dumps(graph.to_dict(), indent=2) + "\n", encoding="utf-8")
    check_written(out, started)
    print(terminal_safe(f"wrote {out}: " + ", ".join(f"{k} {v}" for k, v in summary.items())))
    for warning in graph.metadata.get("import_warnings", []):
        print(terminal_safe(f"warning: {warning}"))
    return 0


def _check_limits(source: Path, graph: SceneGraph) -> None:
    """The converted graph must be one the service accepts (CECI_MAX_NODES, names,
    coordinates). Raises CliError."""
    limits = cli_limits()
    if len(graph.nodes) > limits.max_nodes:
        raise CliError(f"{source}: {GraphTooLargeError(len(graph.nodes), limits.max_nodes)}")
    problems = limit_problems(graph, limits)
    if problems:
        exc = SceneGraphError(problems)
        raise CliError(
            f"{source}: the converted graph is over the service's limits:\n{problem_lines(exc)}"
        )


def _convert(
    args: argparse.Namespace, mapping: RawMapping | None
) -> tuple[SceneGraph, dict[str, Any]]:
    if args.source_format == "mp3d":
        config = Mp3dImportConfig(
            adjacency_tolerance_m=args.adjacency_tolerance, room_labels=args.room_labels
        )
        graph = load_mp3d_house(args.input, config, mapping)
        c = graph.metadata["mp3d_counts"]
        summary = {
            "rooms": c["rooms"],
            "objects mapped": c["objects_mapped"],
            "objects unknown": c["objects_unknown"],
            "objects dropped": c["objects_dropped"],
            "objects without category": c["objects_without_category"],
            "adjacency edges": c["adjacent_edges"],
        }
        return graph, summary
    if args.source_format == "spark-dsg":
        graph = load_spark_dsg_json(args.input, mapping).graph
    else:
        graph = from_node_link(read_json(args.input))
    summary = {layer.value + "s": len(graph.nodes_in(layer)) for layer in Layer}
    summary["adjacency edges"] = len(graph.adjacent_edges())
    return graph, summary
