"""Helpers shared by the `ceci affordance`, `plan` and `serve` commands: the model and error output."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any


class CliError(Exception):
    """A user-facing CLI failure: printed to stderr without a traceback, exit code 2."""


EXIT_USAGE = 2


def fail(prog: str, exc: BaseException) -> int:
    """Print `ceci <prog>: <message>` to stderr and return exit code 2."""
    print(f"ceci {prog}: {exc}", file=sys.stderr)
    return EXIT_USAGE


def add_model_path(parser: Any) -> None:
    """The `--model-path` flag (default: $CECI_MODEL_PATH, else the shipped checkpoint)."""
    parser.add_argument(
        "--model-path",
        metavar="PT",
        default=None,
        help="CECI checkpoint (default: $CECI_MODEL_PATH, else the shipped model)",
    )


def load_predictor(model_path: str | None) -> Any:
    """Load the predictor from `model_path` or the settings' default. Raises CliError."""
    from model.nn.checkpoint import CheckpointError
    from model.nn.predictor import Predictor
    from service.api.config import Settings

    path = Path(model_path) if model_path is not None else Settings().model_path
    try:
        return Predictor.from_checkpoint(path)
    except CheckpointError as exc:
        raise CliError(f"cannot load the model: {exc}") from exc


def print_warnings(warnings: list[str]) -> None:
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)
