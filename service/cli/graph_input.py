"""Graph files for `ceci affordance` and `ceci plan`: `--format` and `--labelspace`, reading with
the service's readers and limits, and writing an annotated copy (`--out`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from model.files import OutputWriteError, atomic_path
from model.graph.errors import GraphTooLargeError, SceneGraphError
from model.graph.scene_graph import SceneGraph
from model.graph.types import GraphLimits
from model.interop import formats
from model.interop.extras import HYDRA_EXTRA, MissingExtraError
from model.taxonomy.label_space import LabelSpace, LabelSpaceError, load_label_space
from service.cli.common import (
    CliError,
    CliFailure,
    add_options,
    check_written,
    prepare_output,
    read_json,
)

if TYPE_CHECKING:
    from service.api.config import Settings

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
    """The `--format`, `--labelspace` and `--out` flags."""
    parser.add_argument(
        "--format",
        choices=format_choices(),
        default=AUTO,
        help="input format: our scene-graph JSON or a Spark-DSG graph (.json or .sparkdsg; "
        f"needs '{HYDRA_EXTRA}') (default: %(default)s)",
    )
    add_labelspace_arg(parser)
    help_out = "Spark-DSG input only: write a copy annotated with the results (default: none)"
    parser.add_argument("--out", metavar="FILE", default=None, help=help_out)


def add_labelspace_arg(parser: Any) -> None:
    """`--labelspace FILE`: names for a Spark-DSG graph's semantic-label ids."""
    text = (
        "Spark-DSG input: a Hydra label space (YAML, label_names: [{label, name}]) naming the "
        "objects' semantic_label ids the graph's own labelspaces leave unnamed; unset: "
        "$CECI_LABELSPACE when it is a file"
    )
    add_options(parser, ("--labelspace", Path, None, "FILE", text))


def cli_settings() -> Settings:
    """The service's settings (`CECI_*`). Raises CliError naming each invalid one."""
    from pydantic import ValidationError

    from service.api.config import Settings

    try:
        return Settings()
    except ValidationError as exc:
        problems = "; ".join(
            f"CECI_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in exc.errors()
        )
        raise CliError(f"invalid setting: {problems}") from exc


def cli_limits() -> GraphLimits:
    """The service's graph limits (`CECI_*`)."""
    return GraphLimits.from_settings(cli_settings())


def cli_label_space(path: Path | None) -> LabelSpace | None:
    """`--labelspace`, else the `CECI_LABELSPACE` file (a folder names no default). Raises
    CliError naming the file and line."""
    if path is None:
        configured = cli_settings().label_spaces
        return configured.default if configured is not None else None
    try:
        return load_label_space(path)
    except LabelSpaceError as exc:
        raise CliError(f"--labelspace: {exc}") from exc


def problem_lines(exc: SceneGraphError) -> str:
    """The problems of `exc`, one indented line each."""
    lines = [f"  {prob.msg}" if not prob.loc else f"  {prob}" for prob in exc.problems]
    if exc.omitted:
        lines.append(f"  ... and {exc.omitted} more problem(s)")
    return "\n".join(lines)


def read_graph_input(path: str | Path, fmt: str, labelspace: Path | None = None) -> GraphInput:
    """Read `path` as `fmt` (one of `format_choices()`), semantic labels named by `labelspace`
    (see `cli_label_space`). Raises CliError listing every problem."""
    p = Path(path)
    graph_format = formats.detect_file(p) if fmt == AUTO else formats.get(fmt)
    assert graph_format.read is not None  # `--format` offers served formats only
    label_space = cli_label_space(labelspace)
    source = read_json(p) if graph_format.reads_json else p
    try:
        read = graph_format.read(source, cli_limits(), label_space)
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
    refusals: tuple[type[Exception], ...] = source.format.errors
    started = time.time()
    try:
        # The library writes to a path and does not report every failed write (a full disk
        # leaves a short file): write beside `out`, read it back, and only then rename.
        with atomic_path(out) as tmp:
            annotate(source.origin, tmp, nodes, plan)
            _check_readable(source, tmp, out)
    except OutputWriteError as exc:
        raise CliFailure(f"--out: {exc}") from exc
    except refusals as exc:
        raise CliError(f"--out {str(out)!r}: {exc}") from exc
    return check_written(Path(out), started)


def _check_readable(source: GraphInput, written: Path, out: str | Path) -> None:
    """OutputWriteError naming `out` unless `written` reads back as Spark-DSG (the one format
    with `annotate`)."""
    from model.interop.spark_dsg_io import load_spark_dsg

    if not written.is_file():
        raise OutputWriteError(out, OSError("it was not written (the library reported no error)"))
    unreadable: tuple[type[Exception], ...] = (*source.format.errors, OSError, ValueError)
    try:
        load_spark_dsg(written)
    except unreadable as exc:
        reason = OSError(f"the written file does not read back ({exc})")
        raise OutputWriteError(out, reason) from exc
