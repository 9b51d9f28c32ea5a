"""Shared benchmark helpers: result rows, bounded median timing, percentiles, synthetic
buildings, networks (torch is imported only by the network helpers).

Every timing loop here stops after `repeats` runs or `budget_s` seconds, whichever comes first,
and always reports a median. Alternating timings (`time_interleaved`) run each candidate once
per round, so drift on a shared machine hits a candidate and its reference alike.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from model.data.synthetic import SyntheticConfig, generate_building
from model.graph.scene_graph import SceneGraph
from model.paths import DEFAULT_CHECKPOINT, V1_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

if TYPE_CHECKING:
    from model.nn.config import ModelConfig
    from model.nn.gcn import CECINet

REPO_ROOT = Path(__file__).resolve().parent.parent
RESULTS_PATH = REPO_ROOT / "bench" / "results.json"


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


@dataclass(frozen=True)
class Timing:
    """Median of `runs` timed calls, in seconds."""

    median_s: float
    runs: int

    @property
    def ms(self) -> float:
        return self.median_s * 1e3


def time_median(
    fn: Callable[[], object],
    repeats: int = 30,
    warmup: int = 2,
    budget_s: float = 5.0,
    clock: Callable[[], float] = time.perf_counter,
) -> Timing:
    """Median time of `fn()` by `clock`: at most `repeats` runs and about `budget_s` seconds."""
    return time_interleaved({"fn": fn}, repeats, warmup, budget_s, clock)["fn"]


def time_interleaved(
    fns: Mapping[str, Callable[[], object]],
    repeats: int = 30,
    warmup: int = 2,
    budget_s: float = 10.0,
    clock: Callable[[], float] = time.perf_counter,
) -> dict[str, Timing]:
    """Median time of each function, timed in alternating rounds (bounded in count and time).

    `clock` is wall time by default; `time.process_time` gives CPU time, which other processes
    on the machine barely disturb. The time budget is always wall time.
    """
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
    return {name: Timing(statistics.median(vals), len(vals)) for name, vals in samples.items()}


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0-100) of `values`, linear interpolation."""
    return float(np.percentile(np.asarray(values, dtype=np.float64), q))


def building(nodes: int, seed: int = 0, objects_per_room: int = 20) -> SceneGraph:
    """A synthetic building with at least `nodes` nodes (building → rooms → objects)."""
    cfg = SyntheticConfig.for_nodes(nodes, objects_per_room=objects_per_room, seed=seed)
    return generate_building(cfg)


def building_json(nodes: int, seed: int = 0, objects_per_room: int = 20) -> dict[str, Any]:
    """`building(...)` as the JSON dict the HTTP API accepts."""
    return building(nodes, seed, objects_per_room).to_dict()


@dataclass(frozen=True)
class Vocabulary:
    """The taxonomy and raw mapping every encoded benchmark graph uses."""

    taxonomy: Taxonomy
    mapping: RawMapping


def vocabulary() -> Vocabulary:
    """Load the packaged taxonomy and raw mapping."""
    tax = load_taxonomy()
    return Vocabulary(tax, load_raw_mapping(taxonomy=tax))


def random_network(config: ModelConfig, seed: int = 0) -> CECINet:
    """An eval-mode CECINet with random weights and non-trivial BatchNorm running statistics."""
    import torch

    from model.nn.gcn import CECINet

    gen = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    net = CECINet(config)
    with torch.no_grad():
        for bn in net.norms:
            assert isinstance(bn, torch.nn.BatchNorm1d)
            assert bn.running_mean is not None and bn.running_var is not None
            bn.running_mean.copy_(torch.rand(bn.num_features, generator=gen) * 2 - 1)
            bn.running_var.copy_(torch.rand(bn.num_features, generator=gen) * 1.5 + 0.5)
            bn.weight.copy_(torch.rand(bn.num_features, generator=gen) + 0.5)
            bn.bias.copy_(torch.rand(bn.num_features, generator=gen) - 0.5)
    return net.eval()


def bench_network(taxonomy: Taxonomy) -> tuple[CECINet, str]:
    """The v1 GCN: the shipped checkpoint's when it is one, else the previous shipped model's
    (`ceci_1.pt`), else a random one; and which it is."""
    from model.nn.checkpoint import CheckpointError, load_checkpoint
    from model.nn.config import ModelConfig
    from model.nn.gcn import CECINet

    for path in (DEFAULT_CHECKPOINT, V1_CHECKPOINT):
        if path.is_file():
            try:
                net = load_checkpoint(path, taxonomy).model.eval()
            except CheckpointError:
                continue
            if isinstance(net, CECINet):
                return net, f"checkpoint {path.name}"
    cfg = ModelConfig(num_labels=len(taxonomy.input_labels), num_outputs=taxonomy.num_outputs)
    return random_network(cfg), "random"
