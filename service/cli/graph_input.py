"""Graph files for `ceci affordance` and `ceci plan`: the `--format` flag, reading either format,
and writing an annotated Spark-DSG copy (`--out`).

Graphs are checked as the service checks a request's graph: the same `model.graph` validation
and the same limits (`GraphLimits` from the service's Settings, so `CECI_MAX_NODES`,
`CECI_MAX_NAME_CHARS` and `CECI_MAX_COORDINATE_M` apply here too).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop.spark_dsg import (
    MissingExtraError,
    SparkDsgError,
    annotate_spark_dsg,
    extra_metadata,
    save_spark_dsg,
)
from service.cli.common import CliError, check_written, prepare_output, read_json

if TYPE_CHECKING:  # service.pipeline imports torch: loaded only when a command runs
    from service.pipeline import SparkDsgInput

FORMATS = ("auto", "scene-graph", "spark-dsg")


@dataclass(frozen=True, slots=True)
class GraphInput:
    """The graph to predict on and, for Spark-DSG input, the DSG it came from."""

    graph: SceneGraph
    spark: SparkDsgInput | None = None


def add_format_args(parser: Any) -> None:
    """The `--format` and `--out` flags."""
    parser.add_argument(
        "--format",
        choices=FORMATS,
        default="auto",
        help="input format: our scene-graph JSON, or a Spark-DSG (Hydra) graph saved by "
        "DynamicSceneGraph.save (.json or binary .sparkdsg); auto detects Spark-DSG JSON by its "
        "SPARK_DSG_header key (default: %(default)s). Spark-DSG needs 'ceci-planner[hydra]'",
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


def read_graph(path: str | Path, limits: GraphLimits | None = None) -> SceneGraph:
    """Read and validate a scene-graph JSON file (default limits: `cli_limits()`). Raises
    CliError listing the problems."""
    p = Path(path)
    data: Any = read_json(p)
    try:
        return SceneGraph.from_dict(data, limits if limits is not None else cli_limits())
    except GraphTooLargeError as exc:
        raise CliError(f"{str(p)!r}: {exc}") from exc
    except SceneGraphError as exc:
        raise CliError(f"{str(p)!r} is not a valid scene graph:\n{problem_lines(exc)}") from exc


def read_graph_input(path: str | Path, fmt: str) -> GraphInput:
    """Read `path` as `fmt` (one of FORMATS). Raises CliError listing every problem."""
    from service.pipeline import read_spark_dsg_input

    p = Path(path)
    if fmt == "auto":
        fmt = "spark-dsg" if p.suffix == ".sparkdsg" or _looks_like_spark_dsg(p) else "scene-graph"
    limits = cli_limits()
    if fmt == "scene-graph":
        return GraphInput(read_graph(p, limits))
    try:
        spark = read_spark_dsg_input(p, limits)
    except GraphTooLargeError as exc:
        raise CliError(f"{str(p)!r}: {exc}") from exc
    except MissingExtraError as exc:
        raise CliError(str(exc)) from exc
    except SceneGraphError as exc:
        raise CliError(
            f"{str(p)!r} is not a usable Spark-DSG graph:\n{problem_lines(exc)}"
        ) from exc
    return GraphInput(spark.converted.graph, spark)


def _looks_like_spark_dsg(path: Path) -> bool:
    """Whether `path` holds JSON that `detect_format` calls Spark-DSG (False when unreadable:
    the scene-graph reader then reports why)."""
    from service.pipeline import detect_format

    try:
        data = read_json(path)
    except CliError:
        return False
    return detect_format(data) == "spark_dsg"


def check_out(source: GraphInput, out: str | None) -> None:
    """`--out` needs Spark-DSG input, and a place that can be written (checked before any
    work; missing folders are created). Raises CliError or CliFailure."""
    if out is None:
        return
    if source.spark is None:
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
    """Save the input DSG with `metadata["affordance"]` on each of `nodes` (POST /affordance
    items) and `plan` under the graph metadata key `"plan"`. Raises CliError."""
    if source.spark is None:
        raise CliError("--out needs Spark-DSG input")
    affordances = {n["id"]: n["affordances"] for n in nodes}
    started = time.time()
    try:
        annotated = annotate_spark_dsg(
            source.spark.dsg,
            affordances,
            plan,
            source.spark.converted.id_map,
            extra_metadata(nodes),  # source and explanation, when computed
        )
        written = save_spark_dsg(annotated, out, include_mesh=True)  # its output captured
    except (SparkDsgError, OSError) as exc:
        raise CliError(f"--out {str(out)!r}: {exc}") from exc
    return check_written(written, started)
