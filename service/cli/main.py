"""The `ceci` command line: `main` runs one command module and turns every error into one line
`ceci <command>: error: <message>` and an exit code."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from service.cli.common import (
    EXIT_BROKEN_PIPE,
    EXIT_FAILURE,
    CliError,
    HelpFormatter,
    error_line,
    terminal_safe,
)

# Each module exports `register(subparsers)`, which adds its parser (`common.add_command`).
COMMAND_MODULES: tuple[str, ...] = (
    "dataset",
    "train",
    "evaluate",
    "model_card",
    "serve",
    "affordance",
    "plan",
    "import_graph",
    "taxonomy",
)
EXIT_INTERRUPTED = 130  # 128 + SIGINT


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ceci",
        description="CECI commonsense affordance estimation and task planning on 3D scene graphs.",
        epilog="Example: ceci serve --port 8000\n"
        "Exit status: 0 done, 2 bad usage or input, 1 failure.",
        formatter_class=HelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"service.cli.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run `ceci ARGV`; returns the exit status (argparse exits 2 itself on bad usage)."""
    prog = "ceci"
    try:
        args = build_parser().parse_args(argv)
        prog = getattr(args, "cli_prog", None) or f"ceci {args.command}"
        code = int(args.func(args) or 0)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        return _stdout_closed()
    except CliError as exc:
        print(terminal_safe(error_line(prog, exc)), file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(error_line(prog, "interrupted"), file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:  # an output that cannot be written, a full disk...
        where = f"{exc.filename}: " if exc.filename else ""
        print(terminal_safe(error_line(prog, f"{where}{exc.strerror or exc}")), file=sys.stderr)
        return EXIT_FAILURE
    except Exception as exc:  # a bug: keep the traceback, then the one error line
        traceback.print_exc()
        message = f"unexpected {type(exc).__name__}: {str(exc)[:500]}"
        print(terminal_safe(error_line(prog, message)), file=sys.stderr)
        return EXIT_FAILURE


def _stdout_closed() -> int:
    """The reader of stdout went away: point stdout at /dev/null and stop quietly."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout is not a file descriptor (e.g. captured in tests)
        pass
    return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
