"""Model forward benchmarks: FastCECI vs the reference torch_geometric CECINet, same weights.

Both sides go from an `EncodedGraph` to per-category probabilities (graph building included):
the reference as `predict(net, graph_data(enc), mask)`, the fast path as `FastCECI.probs`.
Arithmetic efficiency compares the fast forward's dense-equivalent FLOP rate at 10,000 nodes
with plain `torch.mm` on the same shapes, timed in the same run.
"""

from __future__ import annotations

import torch

from bench.common import (
    Row,
    Vocabulary,
    bench_network,
    encoded_building,
    time_interleaved,
    vocabulary,
)
from model.data.encoding import EncodedGraph
from model.nn.fast_inference import FastCECI, adjacency
from model.nn.network import CECINet, category_mask, graph_data, predict

SIZES = (200, 2_000, 10_000)
SPEEDUP_GOAL = 3.0
EFFICIENCY_GOAL = 0.60
EFFICIENCY_NODES = 10_000


def _speedup_row(
    net: CECINet, fast: FastCECI, enc: EncodedGraph, mask: torch.Tensor, source: str
) -> Row:
    n = enc.num_nodes
    repeats = 200 if n <= 500 else 60 if n <= 5_000 else 20
    t = time_interleaved(
        {
            "reference": lambda: predict(net, graph_data(enc), mask),
            "fast": lambda: fast.probs(enc, mask),
        },
        repeats=repeats,
        warmup=3,
        budget_s=12.0,
    )
    ratio = t["reference"].median_s / t["fast"].median_s
    return Row(
        what=f"model forward, {n:,} nodes (fast vs torch_geometric)",
        goal=f">= {SPEEDUP_GOAL:g}x faster",
        measured=f"{ratio:.1f}x ({t['fast'].ms:.3f} ms vs {t['reference'].ms:.3f} ms)",
        met=ratio >= SPEEDUP_GOAL,
        details={
            "nodes": n,
            "edges": int(enc.edge_index.shape[1]),
            "fast_ms": t["fast"].ms,
            "reference_ms": t["reference"].ms,
            "speedup": ratio,
            "runs": t["fast"].runs,
            "weights": source,
            "torch_threads": torch.get_num_threads(),
        },
    )


def forward_flops(fast: FastCECI, num_nodes: int, nnz: int) -> tuple[float, list[tuple[int, int]]]:
    """Dense-equivalent FLOPs of one forward pass, and the (in, out) shape of each layer.

    Per layer: 2·N·in·out for h·W (the first layer counted as the one-hot matmul it replaces)
    plus 2·nnz·width for the sparse aggregation at the width it runs at.
    """
    shapes: list[tuple[int, int]] = []
    flops = 0.0
    for layer in (fast.first, *fast.layers):
        d_in, d_out = (int(s) for s in layer.weight.shape)
        shapes.append((d_in, d_out))
        width = d_out if layer.weight_first or layer is fast.first else d_in
        flops += 2.0 * num_nodes * d_in * d_out + 2.0 * nnz * width
    return flops, shapes


def _efficiency_row(fast: FastCECI, enc: EncodedGraph) -> Row:
    n = enc.num_nodes
    adj = adjacency(enc.edge_index, n)  # [N, N] CSR
    nnz = int(adj.values().numel())
    labels = torch.from_numpy(enc.labels)  # [N]
    flops, shapes = forward_flops(fast, n, nnz)
    gen = torch.Generator().manual_seed(0)
    xs = [torch.randn(n, d_in, generator=gen) for d_in, _ in shapes]  # [N, in] each
    ws = [torch.randn(d_in, d_out, generator=gen) for d_in, d_out in shapes]  # [in, out] each
    dense_flops = sum(2.0 * n * d_in * d_out for d_in, d_out in shapes)

    def matmuls() -> None:
        with torch.inference_mode():
            for x, w in zip(xs, ws, strict=True):
                torch.mm(x, w)  # [N, out]

    t = time_interleaved(
        {
            "forward": lambda: fast.forward_adjacency(labels, adj),
            "matmul": matmuls,
            "adjacency": lambda: adjacency(enc.edge_index, n),
        },
        repeats=40,
        warmup=3,
        budget_s=10.0,
    )
    fwd_rate = flops / t["forward"].median_s / 1e9
    mm_rate = dense_flops / t["matmul"].median_s / 1e9
    frac = fwd_rate / mm_rate
    return Row(
        what=f"arithmetic efficiency, {n:,} nodes (vs torch.mm, same shapes)",
        goal=f">= {EFFICIENCY_GOAL:.0%} of matmul rate",
        measured=f"{frac:.0%} ({fwd_rate:.1f} vs {mm_rate:.1f} GFLOP/s)",
        met=frac >= EFFICIENCY_GOAL,
        details={
            "nodes": n,
            "nnz": nnz,
            "forward_flops": flops,
            "forward_ms": t["forward"].ms,
            "forward_gflops": fwd_rate,
            "matmul_flops": dense_flops,
            "matmul_ms": t["matmul"].ms,
            "matmul_gflops": mm_rate,
            "adjacency_build_ms": t["adjacency"].ms,
            "fraction": frac,
            "torch_threads": torch.get_num_threads(),
        },
    )


def run(vocab: Vocabulary | None = None) -> list[Row]:
    """Speedup rows at 200 / 2,000 / 10,000 nodes, then the efficiency row."""
    voc = vocab or vocabulary()
    net, source = bench_network(voc.taxonomy)
    fast = FastCECI.from_network(net)
    mask = category_mask(list(voc.taxonomy.output_slices.values()), voc.taxonomy.num_outputs)
    encs = {n: encoded_building(n, voc, seed=1) for n in SIZES}
    rows = [_speedup_row(net, fast, encs[n], mask, source) for n in SIZES]
    big = encs.get(EFFICIENCY_NODES) or encoded_building(EFFICIENCY_NODES, voc, seed=1)
    rows.append(_efficiency_row(fast, big))
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row.what}: {row.measured} (goal {row.goal}, met={row.met})")
