"""Prediction cost: `Predictor.predict(graph)` (encoding, forward, result dicts) of the shipped
(v2) model and of v1 against the yardstick of the ratio rows, one forward of a plain
torch_geometric GCN (`PlainGCN`: 9 `GCNConv` layers at width 128, ReLU between, random weights,
default normalization) on the graph's one-hot labels and its `contains` edges both ways, on the
same synthetic building. Timed by CPU time when torch runs one thread, else by wall time."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from itertools import pairwise
from typing import Any

import torch
from torch_geometric.nn import GCNConv
from torch_geometric.utils import to_undirected

from bench.common import Row, building, time_interleaved
from model.data.encoding import encode_graph
from model.graph.scene_graph import SceneGraph
from model.nn.checkpoint import CheckpointError, load_checkpoint
from model.nn.config import ModelConfig
from model.nn.gcn import CECINet
from model.nn.predictor import DEFAULT_CHECKPOINT, ModelInfo, Predictor
from model.paths import V1_CHECKPOINT
from model.taxonomy.raw_mapping import RawMapping, load_raw_mapping
from model.taxonomy.taxonomy import Taxonomy, load_taxonomy

PREDICT_SIZES = (200, 10_000)
LAYERS = 9
WIDTH = 128


class PlainGCN(torch.nn.Module):
    """`layers` GCNConv layers: in_channels → width → ... → width."""

    def __init__(self, in_channels: int, width: int = WIDTH, layers: int = LAYERS):
        super().__init__()
        dims = [in_channels] + [width] * layers
        self.convs = torch.nn.ModuleList(GCNConv(a, b) for a, b in pairwise(dims))

    def forward(self, x: torch.Tensor, edge_index: torch.Tensor) -> torch.Tensor:
        # x: [N, in_channels]; edge_index: [2, E]; returns [N, width]
        for i, conv in enumerate(self.convs):
            x = conv(x, edge_index)
            if i < len(self.convs) - 1:
                x = torch.relu(x)
        return x


def prepare(
    graph_json: Mapping[str, Any],
    taxonomy: Taxonomy | None = None,
    mapping: RawMapping | None = None,
) -> tuple[Callable[[], None], dict[str, Any]]:
    """A function running one `PlainGCN` forward on `graph_json` (inputs built now), and what
    it runs."""
    tax = taxonomy or load_taxonomy()
    enc = encode_graph(
        SceneGraph.from_dict(graph_json), tax, mapping or load_raw_mapping(taxonomy=tax)
    )
    x = torch.nn.functional.one_hot(torch.from_numpy(enc.labels), len(tax.input_labels)).float()
    edge_index = to_undirected(torch.from_numpy(enc.edge_index), num_nodes=enc.num_nodes)
    torch.manual_seed(0)
    net = PlainGCN(x.shape[1]).eval()

    def forward() -> None:
        with torch.inference_mode():
            net(x, edge_index)  # x: [N, num_labels]; edge_index: [2, 2E]

    info = {
        "nodes": int(x.shape[0]),
        "edges": int(edge_index.shape[1]),
        "in_channels": int(x.shape[1]),
        "layers": LAYERS,
        "width": WIDTH,
        "torch_threads": torch.get_num_threads(),
    }
    return forward, info


def v1_network(taxonomy: Taxonomy) -> tuple[CECINet, str]:
    """The v1 GCN: the shipped checkpoint's when it is one, else `ceci_1.pt`'s, else a random
    one with non-trivial BatchNorm statistics; and which it is."""
    for path in (DEFAULT_CHECKPOINT, V1_CHECKPOINT):
        if path.is_file():
            try:
                net = load_checkpoint(path, taxonomy).model.eval()
            except CheckpointError:
                continue
            if isinstance(net, CECINet):
                return net, f"checkpoint {path.name}"
    torch.manual_seed(0)
    net = CECINet(ModelConfig(len(taxonomy.input_labels), num_outputs=taxonomy.num_outputs))
    with torch.no_grad():
        for bn in net.norms:
            assert isinstance(bn, torch.nn.BatchNorm1d)
            assert bn.running_mean is not None and bn.running_var is not None
            bn.running_mean.uniform_(-1, 1)
            bn.running_var.uniform_(0.5, 2.0)
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.5, 0.5)
    return net.eval(), "random"


def _predict_row(predictor: Predictor, nodes: int, model: str) -> Row:
    graph = building(nodes, seed=1)
    yardstick, _ = prepare(graph.to_dict(), predictor.taxonomy, predictor.mapping)
    n = len(graph.nodes)
    one_thread = torch.get_num_threads() == 1  # CPU time: other processes barely move it
    t = time_interleaved(
        {"predict": lambda: predictor.predict(graph), "gcn128": yardstick},
        repeats=200 if n <= 500 else 20,
        warmup=3,
        budget_s=12.0,
        clock=time.process_time if one_thread else time.perf_counter,
    )
    (predict_s, runs), (gcn_s, _) = t["predict"], t["gcn128"]
    ratio = predict_s / gcn_s
    return Row(
        what=f"Predictor.predict ({model}), {n:,} nodes (vs one torch_geometric GCN-128 pass)",
        goal="<= 1x the GCN-128 pass",
        measured=f"{ratio:.2f}x ({predict_s * 1e3:.3f} ms vs {gcn_s * 1e3:.3f} ms)",
        met=ratio <= 1.0,
        details={
            "nodes": n,
            "predict_ms": predict_s * 1e3,
            "gcn128_ms": gcn_s * 1e3,
            "ratio": ratio,
            "model": model,
            "weights": predictor.info.version,
            "runs": runs,
            "clock": "process cpu time" if one_thread else "wall time",
            "torch_threads": torch.get_num_threads(),
        },
    )


def run() -> list[Row]:
    """The prediction rows of the shipped (v2) model and of v1, measured in the same run."""
    served = Predictor.from_checkpoint(DEFAULT_CHECKPOINT)
    net, source = v1_network(served.taxonomy)
    v1 = Predictor(net, served.taxonomy, served.mapping, ModelInfo("bench", source, ""))
    return [
        row
        for n in PREDICT_SIZES
        for row in (_predict_row(served, n, "v2"), _predict_row(v1, n, "v1"))
    ]
