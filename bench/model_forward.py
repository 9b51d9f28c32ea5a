"""Model forward benchmarks: the fast paths vs their reference networks, same weights.

v1 rows: FastCECI vs the reference torch_geometric CECINet (the v1 weights: the shipped file when
it is a GCN, else `ceci_v1.pt`). v2 rows: `Predictor.forward_all` (FastContextNet and the
probabilities of all three heads) vs `model.nn.context.reference_outputs` (the autograd network
in eval mode), both from an `EncodedGraph`, inputs built inside; the shipped v2 weights.

Speedup rows: both sides go from an `EncodedGraph` to per-category probabilities (graph
building included): the reference as `predict(net, graph_data(enc), mask)`, the fast path as
`FastCECI.probs`.

Arithmetic efficiency (`forward_flops`): the FLOPs counted are the model's dense-equivalent
work, whatever the fast path executes: per layer 2·N·in·out for h·W (the first layer counted
as the [N, num_labels] one-hot matmul that it replaces by a lookup) plus 2·nnz·w for A @ Y at
the width w the layer aggregates at (nnz: stored entries of A, self-loops included). Bias,
ReLU and the folded BatchNorm are not counted. The reference is `torch.mm` on the same
(in, out) shapes with random [N, in] inputs, in the same process, thread count and
interleaved rounds, its rate Σ 2·N·in·out / time. The forward's time excludes building the
aggregation (reported beside it). Both are timed by CPU time when torch runs one thread
(other processes on the machine then barely move either side) and by wall time otherwise.

Prediction cost: `Predictor.predict(graph)` on a synthetic building (encoding, forward and
the result dicts) against one forward pass of a plain torch_geometric GCN — 9 `GCNConv`
layers of width 128 (48 → 128 → ... → 128 → 12, ReLU between, GCN normalization inside each
layer as by default) — on the same graph's one-hot labels and undirected edges, which are
built before timing: the share of the issue's request-level yardstick that the model costs.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import torch

from bench.common import (
    Row,
    Vocabulary,
    bench_network,
    building,
    encoded_building,
    time_interleaved,
    vocabulary,
)
from model.data.encoding import EncodedGraph, encode_graph
from model.nn.checkpoint import CheckpointError, load_checkpoint
from model.nn.config import ContextConfig
from model.nn.context import ContextNet, LabelLayout, reference_outputs
from model.nn.fast_inference import FastCECI, aggregation
from model.nn.network import CECINet, category_mask, graph_data, predict
from model.nn.predictor import DEFAULT_CHECKPOINT, ModelInfo, Predictor

SIZES = (200, 2_000, 10_000)
SPEEDUP_GOAL = 3.0
EFFICIENCY_GOAL = 0.60
EFFICIENCY_NODES = 10_000
PREDICT_SIZES = (200, 10_000)
YARDSTICK_WIDTH = 128  # the plain GCN a whole request may cost at most
YARDSTICK_LAYERS = 9


def _cpu_clock() -> tuple[Callable[[], float], str]:
    """CPU time with one torch thread (robust to other processes), else wall time."""
    if torch.get_num_threads() == 1:
        return time.process_time, "process cpu time"
    return time.perf_counter, "wall time"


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
    agg = aggregation(enc.edge_index, n)  # A [N, N] in bag form
    nnz = agg.nnz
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

    clock, clock_name = _cpu_clock()
    t = time_interleaved(
        {
            "forward": lambda: fast.forward_aggregation(labels, agg),
            "matmul": matmuls,
            "adjacency": lambda: aggregation(enc.edge_index, n),
        },
        repeats=40,
        warmup=3,
        budget_s=10.0,
        clock=clock,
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
            "clock": clock_name,
            "torch_threads": torch.get_num_threads(),
        },
    )


def yardstick_gcn(num_labels: int, num_outputs: int, seed: int = 0) -> torch.nn.ModuleList:
    """The plain torch_geometric GCN of the request-cost goal, random weights, eval mode."""
    from torch_geometric.nn import GCNConv

    torch.manual_seed(seed)
    widths = [num_labels] + [YARDSTICK_WIDTH] * (YARDSTICK_LAYERS - 1) + [num_outputs]
    convs = torch.nn.ModuleList(GCNConv(widths[i], widths[i + 1]) for i in range(YARDSTICK_LAYERS))
    return convs.eval()


def _predict_row(predictor: Predictor, nodes: int, gcn: torch.nn.ModuleList, model: str) -> Row:
    graph = building(nodes, seed=1)
    data = graph_data(encode_graph(graph, predictor.taxonomy, predictor.mapping))
    num_labels = len(predictor.taxonomy.input_labels)
    x = torch.nn.functional.one_hot(data.labels, num_labels).float()  # [N, L]
    edge_index = data.edge_index  # [2, 2E] undirected

    def yardstick() -> torch.Tensor:
        with torch.no_grad():
            h = x
            for i, conv in enumerate(gcn):
                h = conv(h, edge_index)  # [N, 128] (last: [N, A])
                if i < len(gcn) - 1:
                    h = h.relu()
            return h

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


CONTEXT_SPEEDUP_GOAL = 1.2


def context_network(voc: Vocabulary) -> tuple[ContextNet, str]:
    """The shipped v2 network when the shipped file is one, else random weights."""
    try:
        net = load_checkpoint(DEFAULT_CHECKPOINT, voc.taxonomy).model
    except CheckpointError:
        net = None
    if isinstance(net, ContextNet):
        return net.eval(), f"checkpoint {DEFAULT_CHECKPOINT.name}"
    torch.manual_seed(0)
    tax = voc.taxonomy
    cfg = ContextConfig(num_labels=len(tax.input_labels), num_outputs=tax.num_outputs)
    return ContextNet(cfg).eval(), "random"


def _context_row(net: ContextNet, predictor: Predictor, enc: EncodedGraph, source: str) -> Row:
    n = enc.num_nodes
    tax = predictor.taxonomy
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    layout = LabelLayout.of(tax)
    clock, clock_name = _cpu_clock()
    # The network alone on both sides: the rooms' coherence bound is served after either.
    coherent, predictor.coherent_rooms = predictor.coherent_rooms, False
    try:
        t = time_interleaved(
            {
                "reference": lambda: reference_outputs(net, enc, layout, mask),
                "fast": lambda: predictor.forward_all(enc),
            },
            repeats=200 if n <= 500 else 60 if n <= 5_000 else 20,
            warmup=3,
            budget_s=12.0,
            clock=clock,
        )
    finally:
        predictor.coherent_rooms = coherent
    ratio = t["reference"].median_s / t["fast"].median_s
    return Row(
        what=f"v2 model forward, {n:,} nodes (fast vs reference ContextNet)",
        goal=f">= {CONTEXT_SPEEDUP_GOAL:g}x faster",
        measured=f"{ratio:.1f}x ({t['fast'].ms:.3f} ms vs {t['reference'].ms:.3f} ms)",
        met=ratio >= CONTEXT_SPEEDUP_GOAL,
        details={
            "nodes": n,
            "fast_ms": t["fast"].ms,
            "reference_ms": t["reference"].ms,
            "speedup": ratio,
            "runs": t["fast"].runs,
            "weights": source,
            "clock": clock_name,
            "torch_threads": torch.get_num_threads(),
        },
    )


def run(vocab: Vocabulary | None = None) -> list[Row]:
    """v1 speedup rows at 200 / 2,000 / 10,000 nodes and its efficiency row; v2 speedup rows;
    the prediction rows of the shipped (v2) model and of v1, measured in the same run."""
    voc = vocab or vocabulary()
    net, source = bench_network(voc.taxonomy)
    fast = FastCECI.from_network(net)
    mask = category_mask(list(voc.taxonomy.output_slices.values()), voc.taxonomy.num_outputs)
    encs = {n: encoded_building(n, voc, seed=1) for n in SIZES}
    rows = [_speedup_row(net, fast, encs[n], mask, source) for n in SIZES]
    big = encs.get(EFFICIENCY_NODES) or encoded_building(EFFICIENCY_NODES, voc, seed=1)
    rows.append(_efficiency_row(fast, big))
    v2, v2_source = context_network(voc)
    served = Predictor(v2, voc.taxonomy, voc.mapping, ModelInfo("bench", v2_source, ""))
    rows += [_context_row(v2, served, encs[n], v2_source) for n in SIZES]
    v1 = Predictor(net, voc.taxonomy, voc.mapping, ModelInfo("bench", source, ""))
    gcn = yardstick_gcn(len(voc.taxonomy.input_labels), voc.taxonomy.num_outputs)
    for n in PREDICT_SIZES:
        rows.append(_predict_row(served, n, gcn, "v2"))
        rows.append(_predict_row(v1, n, gcn, "v1"))
    return rows


if __name__ == "__main__":
    for row in run():
        print(f"{row.what}: {row.measured} (goal {row.goal}, met={row.met})")
