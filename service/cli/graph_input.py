"""Graph files for `ceci affordance` and `ceci plan`: the `--format` flag, reading a file in any
served format of `model.interop.formats`, and writing an annotated copy (`--out`).

Graphs are checked as the service checks a request's graph: the same readers and the same
limits (`GraphLimits` from the service's Settings, so `CECI_MAX_NODES`, `CECI_MAX_NAME_CHARS`
and `CECI_MAX_COORDINATE_M` apply here too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop import formats
from model.interop.extras import HYDRA_EXTRA, MissingExtraError
from service.cli.common import CliError, check_written, prepare_output, read_json

AUTO = "auto"


def format_choices() -> list[str]:
    """`--format`'s values: `auto`, then each served format's CLI name."""
    return [AUTO, *(f.cli_name for f in formats.served())]


@dataclass(frozen=True, slots=True)
class GraphInput:
    """The graph to predict on, its format, and the format's own graph it came from."""

    graph: SceneGraph
    format: formats.GraphFormat = formats.DEFAULT
    origin: Any = None


def add_format_args(parser: Any) -> None:
    """The `--format` and `--out` flags."""
    parser.add_argument(
        "--format",
        choices=format_choices(),
        default=AUTO,
        help="input format: our scene-graph JSON, or a Spark-DSG (Hydra) graph saved by "
        "DynamicSceneGraph.save (.json or binary .sparkdsg); auto detects Spark-DSG JSON by its "
        f"SPARK_DSG_header key (default: %(default)s). Spark-DSG needs '{HYDRA_EXTRA}'",
    )
    parser.add_argument(
        "--out",
        metavar="FILE",
        default=None,
        help="Spark-DSG input only: write a copy annotated with the results (.json or .sparkdsg; "
        "default: none)",
    )


def cli_limits() -> GraphLimits:
    """The service's graph limits, from the same Settings (and so `CECI_*` variables)."""
    from service.api.config import Settings

    return GraphLimits.from_settings(Settings())


def problem_lines(exc: SceneGraphError) -> str:
    """The problems of `exc`, one indented line each (at most MAX_PROBLEMS, then a count)."""
    lines = [f"  {prob.msg}" if not prob.loc else f"  {prob}" for prob in exc.problems]
    if exc.omitted:
        lines.append(f"  ... and {exc.omitted} more problem(s)")
    return "\n".join(lines)


def read_graph_input(path: str | Path, fmt: str) -> GraphInput:
    """Read `path` as `fmt` (one of `format_choices()`). Raises CliError listing every problem."""
    p = Path(path)
    graph_format = formats.detect_file(p) if fmt == AUTO else formats.get(fmt)
    assert graph_format.read is not None  # `--format` offers served formats only
    source = read_json(p) if graph_format.reads_json else p
    try:
        read = graph_format.read(source, cli_limits())
    except GraphTooLargeError as exc:
        raise CliError(f"{str(p)!r}: {exc}") from exc
    except MissingExtraError as exc:
        raise CliError(str(exc)) from exc
    except SceneGraphError as exc:
        what = (
            "a valid scene graph"
            if graph_format is formats.DEFAULT
            else f"a usable {graph_format.title} graph"
        )
        raise CliError(f"{str(p)!r} is not {what}:\n{problem_lines(exc)}") from exc
    return GraphInput(read.graph, graph_format, read.origin)


def check_out(source: GraphInput, out: str | None) -> None:
    """`--out` needs input in a format that can be annotated (Spark-DSG), and a place that can
    be written (checked before any work; missing folders are created). Raises CliError or
    CliFailure."""
    if out is None:
        return
    if source.format.annotate is None:
        raise CliError(
            f"--out {out!r} writes an annotated Spark-DSG copy, but the input is our scene-graph "
            "JSON; use --format spark-dsg with a Spark-DSG file"
        )
    prepare_output(out)


def write_annotated(
    source: GraphInput,
    out: str | Path,
    nodes: list[dict[str, Any]],
    plan: dict[str, Any] | None = None,
) -> Path:
    """Save a copy of the input with `metadata["affordance"]` on each of `nodes` (POST
    /affordance items) and `plan` under the graph metadata key `"plan"`. Raises CliError."""
    annotate = source.format.annotate
    if annotate is None:
        raise CliError("--out needs Spark-DSG input")
    refusals: tuple[type[Exception], ...] = (*source.format.errors, OSError)
    started = time.time()
    try:
        written = annotate(source.origin, Path(out), nodes, plan)
    except refusals as exc:
        raise CliError(f"--out {str(out)!r}: {exc}") from exc
    return check_written(written, started)
