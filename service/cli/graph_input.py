"""Graph files for `ceci affordance` and `ceci plan`: the `--format` flag, reading either format,
and writing an annotated Spark-DSG copy (`--out`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from model.graph.scene_graph import SceneGraph, SceneGraphError
from model.interop.spark_dsg import (
    MissingExtraError,
    SparkDsgError,
    annotate_spark_dsg,
    save_spark_dsg,
)
from service.cli.common import CliError, read_graph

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


def read_graph_input(path: str | Path, fmt: str) -> GraphInput:
    """Read `path` as `fmt` (one of FORMATS). Raises CliError listing every problem."""
    from service.pipeline import read_spark_dsg_input

    p = Path(path)
    if fmt == "auto":
        fmt = "spark-dsg" if p.suffix == ".sparkdsg" or _looks_like_spark_dsg(p) else "scene-graph"
    if fmt == "scene-graph":
        return GraphInput(read_graph(p))
    try:
        spark = read_spark_dsg_input(p)
    except MissingExtraError as exc:
        raise CliError(str(exc)) from exc
    except SceneGraphError as exc:
        lines = "\n".join(f"  {prob.msg}" if not prob.loc else f"  {prob}" for prob in exc.problems)
        raise CliError(f"{str(p)!r} is not a usable Spark-DSG graph:\n{lines}") from exc
    return GraphInput(spark.converted.graph, spark)


def _looks_like_spark_dsg(path: Path) -> bool:
    """Whether `path` holds JSON that `detect_format` calls Spark-DSG (False when unreadable:
    the scene-graph reader then reports why)."""
    from service.pipeline import detect_format

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return False
    return detect_format(data) == "spark_dsg"


def check_out(source: GraphInput, out: str | None) -> None:
    """`--out` needs Spark-DSG input. Raises CliError."""
    if out is not None and source.spark is None:
        raise CliError(
            f"--out {out!r} writes an annotated Spark-DSG copy, but the input is our scene-graph "
            "JSON; use --format spark-dsg with a Spark-DSG file"
        )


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
    try:
        annotated = annotate_spark_dsg(
            source.spark.dsg, affordances, plan, source.spark.converted.id_map
        )
        return save_spark_dsg(annotated, out, include_mesh=True)
    except (SparkDsgError, OSError) as exc:
        raise CliError(f"--out {str(out)!r}: {exc}") from exc
