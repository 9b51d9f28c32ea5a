"""Formatting shared by the report and its sections: Markdown table cells and rows, JSON values."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite(x: float) -> float | None:
    """x as a float; None for NaN or an infinity (JSON has neither)."""
    return float(x) if math.isfinite(x) else None


def jsonable(x: Any) -> Any:
    """Plain JSON values: arrays to lists, NaN/inf to None, numpy scalars to Python."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [jsonable(v) for v in x.tolist()]
    if isinstance(x, float | np.floating):
        return finite(float(x))
    if isinstance(x, np.integer | np.bool_):
        return x.item()
    return x


def fmt(x: Any, digits: int = 4) -> str:
    """A table cell: n/a for None, yes/no for booleans."""
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float) and not math.isfinite(x):
        return "n/a"
    return f"{x:.{digits}f}"


def row(cells: list[str]) -> str:
    """A Markdown table row (pipes in cells escaped)."""
    return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"


def header(cells: list[str]) -> list[str]:
    """A Markdown table's header row and rule."""
    return [row(cells), "|" + "---|" * len(cells)]
