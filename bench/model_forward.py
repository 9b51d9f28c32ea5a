"""Prediction cost: `Predictor.predict(graph)` against one naive torch_geometric forward pass.

On a synthetic building, `Predictor.predict` (encoding, the network's forward and the result
dicts) of the shipped (v2) model and of v1 (the paper's GCN: the shipped file when it is one,
else `ceci_1.pt`) is timed against one forward pass of `bench.reference_gcn.PlainGCN` (9
`GCNConv` layers of width 128, GCN normalization inside each layer as by default) on the same
graph's one-hot labels and undirected edges, built before timing: the share of the request-level
yardstick that the model costs. Both are timed by CPU time when torch runs one thread (other
processes on the machine then barely move either side) and by wall time otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from bench.common import Row, Vocabulary, bench_network, building, time_interleaved, vocabulary
from bench.reference_gcn import prepare
from model.nn.predictor import DEFAULT_CHECKPOINT, ModelInfo, Predictor

PREDICT_SIZES = (200, 10_000)


def _cpu_clock() -> tuple[Callable[[], float], str]:
    """CPU time with one torch thread (robust to other processes), else wall time."""
    if torch.get_num_threads() == 1:
        return time.process_time, "process cpu time"
    return time.perf_counter, "wall time"


def _predict_row(predictor: Predictor, nodes: int, model: str) -> Row:
    graph = building(nodes, seed=1)
    yardstick, _ = prepare(graph.to_dict(), Vocabulary(predictor.taxonomy, predictor.mapping))
    n = len(graph.nodes)
    clock, clock_name = _cpu_clock()
    t = time_interleaved(
        {"predict": lambda: predictor.predict(graph), "gcn128": yardstick},
        repeats=200 if n <= 500 else 20,
        warmup=3,
        budget_s=12.0,
        clock=clock,
    )
    ratio = t["predict"].median_s / t["gcn128"].median_s
    return Row(
        what=f"Predictor.predict ({model}), {n:,} nodes (vs one torch_geometric GCN-128 pass)",
        goal="<= 1x the GCN-128 pass",
        measured=f"{ratio:.2f}x ({t['predict'].ms:.3f} ms vs {t['gcn128'].ms:.3f} ms)",
        met=ratio <= 1.0,
        details={
            "nodes": n,
            "predict_ms": t["predict"].ms,
            "gcn128_ms": t["gcn128"].ms,
            "ratio": ratio,
            "model": model,
            "weights": predictor.info.version,
            "runs": t["predict"].runs,
            "clock": clock_name,
            "torch_threads": torch.get_num_threads(),
        },
    )


def run(vocab: Vocabulary | None = None) -> list[Row]:
    """The prediction rows of the shipped (v2) model and of v1, measured in the same run."""
    voc = vocab or vocabulary()
    served = Predictor.from_checkpoint(DEFAULT_CHECKPOINT, voc.taxonomy, voc.mapping)
    net, source = bench_network(voc.taxonomy)
    v1 = Predictor(net, voc.taxonomy, voc.mapping, ModelInfo("bench", source, ""))
    rows = []
    for n in PREDICT_SIZES:
        rows.append(_predict_row(served, n, "v2"))
        rows.append(_predict_row(v1, n, "v1"))
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row.what}: {row.measured} (goal {row.goal}, met={row.met})")
