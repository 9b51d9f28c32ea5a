"""The CECI network: stacked GCN layers over one-hot node labels, and its per-category softmax.

The network returns logits; `category_softmax` turns them into one distribution per node over
its own category's affordances. Training and inference both build their inputs with
`graph_data`, so the two always see the same graph (undirected `contains` edges; GCNConv adds
the self-loops and its symmetric normalization).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.data import Data
from torch_geometric.nn import GCNConv
from torch_geometric.nn.conv.gcn_conv import gcn_norm
from torch_geometric.utils import to_undirected

from model.data.encoding import EncodedGraph
from model.nn.config import ModelConfig


class CECINet(nn.Module):
    """`layers` GCNConv layers; all but the last are followed by BatchNorm1d, ReLU and dropout.

    Self-loops and GCN's symmetric normalization are applied once per forward pass (`gcn_norm`,
    exactly what each GCNConv would otherwise recompute) and shared by every layer.
    """

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        widths = [config.num_labels] + [config.hidden] * (config.layers - 1) + [config.num_outputs]
        self.convs = nn.ModuleList(
            GCNConv(widths[i], widths[i + 1], add_self_loops=False, normalize=False)
            for i in range(config.layers)
        )
        self.norms = nn.ModuleList(nn.BatchNorm1d(config.hidden) for _ in range(config.layers - 1))

    def forward(self, x: Tensor, edge_index: Tensor) -> Tensor:
        """x: float [N, num_labels] one-hot; edge_index: int64 [2, E] undirected → logits [N, A]."""
        # GCNConv's own normalization D^-1/2 (A + I) D^-1/2, computed once for all layers.
        ei, w = gcn_norm(edge_index, None, x.size(0), add_self_loops=True)  # [2, E + N], [E + N]
        h = x
        for i, conv in enumerate(self.convs):
            h = conv(h, ei, w)  # [N, hidden] (last layer: [N, num_outputs])
            if i < len(self.norms):
                h = self.norms[i](h)
                h = F.relu(h)
                h = F.dropout(h, p=self.config.dropout, training=self.training)
        return h


def one_hot_labels(labels: Tensor, num_labels: int) -> Tensor:
    """int64 [N] label indices → float32 [N, num_labels] one-hot features."""
    return F.one_hot(labels, num_labels).to(torch.float32)


def graph_data(enc: EncodedGraph) -> Data:
    """An encoded graph as a PyG `Data`: labels, undirected edges, categories and targets."""
    n = enc.num_nodes
    edge_index = torch.as_tensor(enc.edge_index, dtype=torch.long).reshape(2, -1)  # [2, E]
    data = Data(
        labels=torch.as_tensor(enc.labels, dtype=torch.long),  # [N]
        edge_index=to_undirected(edge_index, num_nodes=n),  # [2, 2E]
        category=torch.as_tensor(enc.category, dtype=torch.long),  # [N]
        num_nodes=n,
    )
    if enc.target is not None and enc.has_target is not None:
        data.target = torch.as_tensor(enc.target, dtype=torch.float32)  # [N, A]
        data.has_target = torch.as_tensor(enc.has_target, dtype=torch.bool)  # [N]
    return data


def category_mask(slices: Sequence[slice], num_outputs: int) -> Tensor:
    """bool [C, A]: row c marks the outputs of category c (from `Taxonomy.output_slices`)."""
    mask = torch.zeros(len(slices), num_outputs, dtype=torch.bool)
    for c, s in enumerate(slices):
        mask[c, s] = True
    return mask


def category_softmax(logits: Tensor, category: Tensor, cat_mask: Tensor) -> Tensor:
    """Softmax of each node's logits within its own category's slice.

    logits: [N, A]; category: int64 [N] (-1: no category); cat_mask: bool [C, A].
    Returns [N, A]: each row with a category sums to 1 over its slice and is 0 elsewhere;
    rows without a category are all 0.
    """
    has_cat = category >= 0  # [N]
    node_mask = cat_mask[category.clamp(min=0)] & has_cat[:, None]  # [N, A]
    # Rows with no category get a full mask so softmax stays finite; they are zeroed below.
    safe_mask = node_mask | ~has_cat[:, None]  # [N, A]
    probs = torch.softmax(logits.masked_fill(~safe_mask, float("-inf")), dim=-1)  # [N, A]
    return probs * node_mask


@torch.no_grad()
def predict(model: CECINet, data: Data, cat_mask: Tensor) -> Tensor:
    """Per-category affordance distributions [N, A] for one (batched) graph, in eval mode."""
    model.eval()
    x = one_hot_labels(data.labels, model.config.num_labels)  # [N, num_labels]
    return category_softmax(model(x, data.edge_index), data.category, cat_mask)
