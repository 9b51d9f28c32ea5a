"""The reference cost of the request ratio rows: one forward pass of a plain torch_geometric GCN.

`PlainGCN`: 9 `GCNConv` layers at width 128 (ReLU between, random weights, GCN normalization
with self-loops computed in every pass, as `GCNConv` does by default). Its input is the graph a
request sends: the nodes' one-hot input labels ([N, num_labels]) and the `contains` edges the
model reads, in both directions. Only the forward pass is timed (inputs built beforehand), in
this process, with this process's torch threads.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from itertools import pairwise
from typing import Any

import torch
from torch_geometric.nn import GCNConv
from torch_geometric.utils import to_undirected

from bench.common import Timing, Vocabulary, time_median, vocabulary
from model.data.encoding import encode_graph
from model.graph.scene_graph import SceneGraph

LAYERS = 9
WIDTH = 128


class PlainGCN(torch.nn.Module):
    """`LAYERS` GCNConv layers: in_channels → WIDTH → ... → WIDTH."""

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


def reference_inputs(
    graph_json: Mapping[str, Any], vocab: Vocabulary
) -> tuple[torch.Tensor, torch.Tensor]:
    """(x [N, num_labels] one-hot float32, edge_index [2, 2E] int64) of a request's graph."""
    enc = encode_graph(SceneGraph.from_dict(graph_json), vocab.taxonomy, vocab.mapping)
    labels = torch.from_numpy(enc.labels)  # [N]
    x = torch.nn.functional.one_hot(labels, len(vocab.taxonomy.input_labels)).float()
    edge_index = to_undirected(torch.from_numpy(enc.edge_index), num_nodes=enc.num_nodes)
    return x, edge_index


def prepare(
    graph_json: Mapping[str, Any], vocab: Vocabulary | None = None
) -> tuple[Callable[[], None], dict[str, Any]]:
    """A function running one `PlainGCN` forward on `graph_json`, and what it runs."""
    voc = vocab or vocabulary()
    x, edge_index = reference_inputs(graph_json, voc)
    torch.manual_seed(0)
    net = PlainGCN(x.shape[1]).eval()

    def forward() -> None:
        with torch.inference_mode():
            net(x, edge_index)

    info = {
        "nodes": int(x.shape[0]),
        "edges": int(edge_index.shape[1]),
        "in_channels": int(x.shape[1]),
        "layers": LAYERS,
        "width": WIDTH,
        "torch_threads": torch.get_num_threads(),
    }
    return forward, info


def forward_time(
    graph_json: Mapping[str, Any], repeats: int = 30, budget_s: float = 10.0
) -> tuple[Timing, dict[str, Any]]:
    """Median time of one `PlainGCN` forward on `graph_json`, and what was measured."""
    forward, info = prepare(graph_json)
    timing = time_median(forward, repeats=repeats, warmup=3, budget_s=budget_s)
    return timing, {**info, "runs": timing.runs}


if __name__ == "__main__":
    from bench.common import building_json

    torch.set_num_threads(1)
    for n in (200, 10_000):
        t, info = forward_time(building_json(n, seed=1))
        print(f"{n} nodes: {t.ms:.3f} ms ({info})")
