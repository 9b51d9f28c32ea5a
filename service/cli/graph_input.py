"""Graph files for `ceci affordance` and `ceci plan`: `--format`, reading with the service's
readers and limits, and writing an annotated copy (`--out`)."""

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
        help="input format: our scene-graph JSON or a Spark-DSG graph (.json or .sparkdsg; "
        f"needs '{HYDRA_EXTRA}') (default: %(default)s)",
    )
    help_out = "Spark-DSG input only: write a copy annotated with the results (default: none)"
    parser.add_argument("--out", metavar="FILE", default=None, help=help_out)


def cli_limits() -> GraphLimits:
    """The service's graph limits (`CECI_*`)."""
    from service.api.config import Settings

    return GraphLimits.from_settings(Settings())


def problem_lines(exc: SceneGraphError) -> str:
    """The problems of `exc`, one indented line each."""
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
        what = f"a usable {graph_format.title} graph"
        what = "a valid scene graph" if graph_format is formats.DEFAULT else what
        raise CliError(f"{str(p)!r} is not {what}:\n{problem_lines(exc)}") from exc
    return GraphInput(read.graph, graph_format, read.origin)


def check_out(source: GraphInput, out: str | None) -> None:
    """`--out` needs Spark-DSG input and a writable place (its folders are created)."""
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
    """Save the input annotated with `nodes` (POST /affordance items) and `plan`."""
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
