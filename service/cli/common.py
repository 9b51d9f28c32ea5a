"""What every `ceci` command shares: errors and exit codes, parsers, common options, outputs.

Exit codes: 0 success; 2 bad usage or input (`CliError`); 1 a failure on valid input
(`CliFailure`); 141 when the reader of stdout closes the pipe.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import subprocess
import sys
import textwrap
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from model.data.dataset import DatasetConfig, HM3DDataset

EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_BROKEN_PIPE = 128 + 13  # 128 + SIGPIPE, what a shell reports for a tool killed by it


class CliError(Exception):
    """Bad usage or bad input: exit 2, no traceback."""

    exit_code = EXIT_USAGE


class CliFailure(CliError):
    """The command failed although its input was fine: exit 1."""

    exit_code = EXIT_FAILURE


def error_line(prog: str, message: object) -> str:
    """`ceci <command>: error: <message>`."""
    return f"{prog}: error: {message}"


def fail(command: str, exc: BaseException) -> int:
    """Print `exc` as the error line to stderr; return its exit code (2 by default)."""
    print(terminal_safe(error_line(f"ceci {command}", exc)), file=sys.stderr)
    return int(getattr(exc, "exit_code", EXIT_USAGE))


@contextmanager
def input_errors(*types: type[BaseException]) -> Iterator[None]:
    """Re-raise `types` as CliError."""
    try:
        yield
    except types as exc:
        raise CliError(str(exc)) from exc


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and the examples in epilogs."""


def add_command(
    subparsers: Any,
    name: str,
    *,
    help: str,
    description: str,
    examples: str,
    func: Callable[[argparse.Namespace], int],
) -> argparse.ArgumentParser:
    """Add a command whose `--help` ends with `examples`; `main` runs `func(args)`."""
    wrapped = "\n\n".join(textwrap.fill(par, 79) for par in description.split("\n\n"))
    parser: argparse.ArgumentParser = subparsers.add_parser(
        name, help=help, description=wrapped, epilog=examples, formatter_class=HelpFormatter
    )
    parser.set_defaults(func=func, cli_prog=parser.prog)
    return parser


class _DeprecatedAlias(argparse.Action):
    """An old flag spelling: stores into the new flag's dest and warns."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kwargs: Any):
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(f"{parser.prog}: warning: {option_string} is now {self.new}", file=sys.stderr)
        setattr(namespace, self.dest, values)


def add_alias(parser: argparse.ArgumentParser, old: str, new: str, **kwargs: Any) -> None:
    """Keep accepting the old spelling `old` of the flag `new` (same type), hidden from --help."""
    dest = new.lstrip("-").replace("-", "_")
    parser.add_argument(
        old,
        dest=dest,
        action=_DeprecatedAlias,
        new=new,
        default=argparse.SUPPRESS,
        help=argparse.SUPPRESS,
        **kwargs,
    )


def checked(
    kind: type[int] | type[float],
    low: float,
    high: float | None = None,
    *,
    open_low: bool = False,
    open_high: bool = False,
) -> Callable[[str], Any]:
    """An argparse `type`: a finite `kind` within [low, high] (`open_*` exclude a bound)."""
    name = "an integer" if kind is int else "a number"
    where = f"{'>' if open_low else '>='} {low}"
    if high is not None:
        where = f"within {'(' if open_low else '['}{low}, {high}{')' if open_high else ']'}"

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {name}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
        if (
            value < low
            or (open_low and value == low)
            or (high is not None and (value > high or (open_high and value == high)))
        ):
            raise argparse.ArgumentTypeError(f"{text} is not {where}")
        return value

    return parse


POSITIVE_INT = checked(int, 1)
NON_NEGATIVE_INT = checked(int, 0)
PROBABILITY = checked(float, 0.0, 1.0)
POSITIVE_FLOAT = checked(float, 0.0, open_low=True)
NON_NEGATIVE_FLOAT = checked(float, 0.0)


FRACTION = checked(float, 0.0, 1.0, open_high=True)


def add_options(parser: argparse.ArgumentParser, *specs: tuple[str, Any, Any, str, str]) -> None:
    """Add each `(flag, type, default, metavar, help)`; the help gains its default."""
    for flag, kind, default, metavar, text in specs:
        help_text = f"{text} (default: %(default)s)"
        parser.add_argument(flag, type=kind, default=default, metavar=metavar, help=help_text)


def comma_list(text: str) -> list[str]:
    """`a,b, c` → ['a', 'b', 'c'], empty items dropped."""
    return [item.strip() for item in text.split(",") if item.strip()]


def add_model_path(parser: argparse.ArgumentParser) -> None:
    text = "CECI checkpoint (default: $CECI_MODEL_PATH, else model/weights/ceci_3.0.pt)"
    parser.add_argument("--model-path", metavar="PT", default=None, help=text)


def model_path(explicit: str | Path | None) -> Path:
    """`explicit`, else the service's `CECI_MODEL_PATH` setting."""
    if explicit is not None:
        return Path(explicit)
    from pydantic import ValidationError

    from service.api.config import Settings

    try:
        return Settings().model_path
    except ValidationError as exc:
        problems = "; ".join(
            f"CECI_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in exc.errors()
        )
        raise CliError(f"invalid setting: {problems}") from exc


def load_predictor(explicit: str | Path | None) -> Any:
    """The predictor for `--model-path` (see `model_path`). Raises CliError."""
    from model.nn.checkpoint import CheckpointError
    from model.nn.predictor import Predictor

    path = model_path(explicit)
    try:
        return Predictor.from_checkpoint(path)
    except CheckpointError as exc:
        raise CliError(f"cannot load the model: {exc}") from exc


def add_mapping(parser: argparse.ArgumentParser) -> None:
    text = "raw-category mapping (default: model/taxonomy/raw_mapping.tsv)"
    parser.add_argument("--mapping", type=Path, default=None, metavar="TSV", help=text)
    add_alias(parser, "--raw-mapping", "--mapping", type=Path, metavar="TSV")


def add_data_options(parser: argparse.ArgumentParser, *, cache: bool) -> None:
    """`--data DIR` and the dataset flags; with `cache`, also `--dataset NPZ`."""
    from model.data.dataset import DatasetConfig

    d, add = DatasetConfig(), parser.add_argument
    where = "(default: $CECI_DATA_DIR, else ../shared/data)"
    add("--data", type=Path, default=None, metavar="DIR", help=f"HM3D data root {where}")
    if cache:
        text = "a cache from `ceci dataset build`, used instead of --data (default: none)"
        add("--dataset", type=Path, default=None, metavar="NPZ", help=text)
    add_options(
        parser,
        ("--augment", NON_NEGATIVE_INT, d.augmentations, "K", "incomplete copies per train scene"),
        ("--drop-fraction", PROBABILITY, d.drop_fraction, "F", "share of a copy's objects deleted"),
        ("--val-fraction", FRACTION, d.val_fraction, "F", "share of train scenes held out"),
        ("--data-seed", NON_NEGATIVE_INT, d.seed, "N", "seed of the split and of the copies"),
        ("--heavy-augment", NON_NEGATIVE_INT, d.heavy_augmentations, "K", "heavy copies per scene"),
    )
    add("--keep-unresolved", action="store_true", help="keep unmapped objects as `unknown` nodes")


def dataset_config(args: argparse.Namespace) -> DatasetConfig:
    """The DatasetConfig of `add_data_options`."""
    from model.data.dataset import DatasetConfig

    return DatasetConfig(
        augmentations=args.augment,
        drop_fraction=args.drop_fraction,
        val_fraction=args.val_fraction,
        seed=args.data_seed,
        heavy_augmentations=args.heavy_augment,
        keep_unresolved=args.keep_unresolved,
    )


def data_root(explicit: Path | None) -> Path:
    """`--data`, else $CECI_DATA_DIR, else ../shared/data; CliError when none is found."""
    from model.paths import data_dir

    root = data_dir(explicit)
    if root is None:
        raise CliError(
            "no data directory: pass --data DIR or set CECI_DATA_DIR "
            "(expected DIR/hm3dsem/HM3DSem-v0.2.zip and DIR/hm3dsem/metadata.csv)"
        )
    return root


def load_data(args: argparse.Namespace, *, progress: bool) -> HM3DDataset:
    """The dataset from `--dataset`, else built from `--data`. Raises CliError."""
    from model.data.dataset import DatasetError, build_dataset
    from model.data.dataset_cache import load_dataset
    from model.taxonomy.taxonomy import load_taxonomy

    with input_errors(DatasetError):
        if getattr(args, "dataset", None) is not None:
            return load_dataset(args.dataset, load_taxonomy())
        return build_dataset(data_root(args.data), dataset_config(args), progress=progress)


def is_tracked(path: Path) -> bool:
    """Whether git tracks `path`."""
    p = path.resolve()
    if not p.exists():
        return False
    try:
        done = subprocess.run(
            ["git", "ls-files", "--error-unmatch", "--", p.name],
            cwd=p.parent,
            capture_output=True,
            timeout=30,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return done.returncode == 0


def check_outputs(paths: list[Path], *, force: bool | None) -> None:
    """Refuse (CliError) to overwrite a git-tracked file unless `force` (None: no --force flag);
    CliFailure when a path cannot be written. Creates nothing."""
    for p in paths:
        if not force and is_tracked(p):
            raise CliError(
                f"{str(p)!r} is tracked by git and would be overwritten; write elsewhere "
                "(e.g. under runs/)" + (" or pass --force" if force is not None else "")
            )
        if p.is_dir():
            raise CliFailure(f"cannot write {str(p)!r}: it is a folder")
        folder = p.parent
        while not folder.exists() and folder != folder.parent:
            folder = folder.parent  # the folders below it will be created
        if not folder.is_dir():
            raise CliFailure(f"cannot write {str(p)!r}: {str(folder)!r} is not a folder")
        if not os.access(folder, os.W_OK | os.X_OK):
            raise CliFailure(f"cannot write {str(p)!r}: {str(folder)!r} is not writable")


def print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(terminal_safe(f"warning: {w}"), file=sys.stderr)


def check_written(path: Path, before: float | None = None) -> Path:
    """CliFailure unless `path` is a non-empty file modified at or after `before` (`time.time()`)."""
    try:
        info = path.stat()
    except OSError as exc:
        raise CliFailure(f"{str(path)!r} was not written ({exc.strerror or exc})") from exc
    if not path.is_file() or info.st_size == 0:
        raise CliFailure(f"{str(path)!r} was not written (it is empty or not a file)")
    if before is not None and info.st_mtime < before - 2.0:  # coarse file-system clocks
        raise CliFailure(f"{str(path)!r} was not written (it is older than this run)")
    return path


def prepare_output(path: str | Path, *, force: bool | None = None) -> Path:
    """`check_outputs` for one path, then create its parent folders."""
    p = Path(path)
    check_outputs([p], force=force)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliFailure(f"cannot write {str(p)!r}: {exc.strerror or exc}") from exc
    return p


MAX_JSON_DEPTH = 1024  # orjson's nesting limit, as for the service's request bodies


def read_json(path: str | Path) -> Any:
    """A JSON file, decoded strictly as the service decodes bodies (orjson); CliError in one line."""
    import orjson

    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CliError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise CliError(f"{str(p)!r} is not UTF-8 text (byte {exc.start})") from exc
    try:
        return orjson.loads(raw)
    except orjson.JSONDecodeError as exc:
        reason = str(exc.msg)
        if "depth limit" in reason:
            reason = f"nested deeper than {MAX_JSON_DEPTH} levels"
        elif "infinity" in reason:
            reason = "a number too large to be finite (at most 1.8e308 in magnitude)"
        raise CliError(
            f"{str(p)!r} is not valid JSON: {reason[:200]} (line {exc.lineno}, column {exc.colno})"
        ) from exc


# C0/C1 controls but newline and tab, DEL, and invisible format characters (bidi, zero-width).
_UNSAFE = re.compile(
    r"[\x00-\x08\x0b-\x1f\x7f-\x9f\u00ad\u061c\u180e\u200b-\u200f\u202a-\u202e\u2060-\u2064\u2066-\u206f\ufeff]"
)


def terminal_safe(text: str) -> str:
    """`text` with control and invisible format characters escaped (`\\x1b`, `\\u202e`)."""
    return _UNSAFE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)
