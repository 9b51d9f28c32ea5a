"""Shared benchmark helpers: result rows, interleaved median timing, percentiles, synthetic
buildings."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from model.data.synthetic import SyntheticConfig, generate_building
from model.graph.scene_graph import SceneGraph

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_PATH = REPO_ROOT / "bench" / "results.json"
EXAMPLE = REPO_ROOT / "examples" / "office_floor.json"


@dataclass
class Row:
    """One line of the benchmark table: what was measured, its goal, the figure and the verdict."""

    what: str
    goal: str
    measured: str
    met: bool | None  # None: no goal (report only) or skipped
    details: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def skipped(what: str, goal: str, why: str) -> Row:
    """A row that could not be measured, saying why."""
    return Row(what, goal, f"skipped: {why}", None, {"skipped": why})


def time_interleaved(
    fns: Mapping[str, Callable[[], object]],
    repeats: int = 30,
    warmup: int = 2,
    budget_s: float = 10.0,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, tuple[float, int]]:
    """(median seconds by `clock`, runs) of each function, timed in alternating rounds, at most
    `repeats` rounds and about `budget_s` seconds of wall time."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    samples: dict[str, list[float]] = {name: [] for name in fns}
    deadline = time.perf_counter() + budget_s
    for _ in range(max(1, repeats)):
        for name, fn in fns.items():
            t0 = clock()
            fn()
            samples[name].append(clock() - t0)
        if time.perf_counter() > deadline:
            break
    return {name: (statistics.median(vals), len(vals)) for name, vals in samples.items()}


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0-100) of `values`, linear interpolation."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))


def building(nodes: int, seed: int = 0) -> SceneGraph:
    """A synthetic building with at least `nodes` nodes (building → rooms → objects)."""
    return generate_building(SyntheticConfig.for_nodes(nodes, objects_per_room=20, seed=seed))


def building_json(nodes: int, seed: int = 0) -> dict[str, Any]:
    """`building(...)` as the JSON dict the HTTP API accepts."""
    return building(nodes, seed).to_dict()
