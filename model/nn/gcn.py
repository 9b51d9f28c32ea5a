"""The paper's GCN (v1): stacked graph convolutions over node labels; it returns logits."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from model.nn.config import ModelConfig


class GraphInputError(ValueError):
    """The graph arrays cannot go through the network; the message says why."""


@dataclass(frozen=True, slots=True)
class Adjacency:
    """Â [N, N] in CSR form: row i holds columns index[offsets[i]:offsets[i + 1]] (ascending)
    with their weights."""

    offsets: Tensor  # int64 [N + 1]
    index: Tensor  # int64 [nnz]
    weight: Tensor  # float32 [nnz]
    num_nodes: int

    @classmethod
    def union(cls, parts: Sequence[Adjacency]) -> Adjacency:
        """The block-diagonal Â of a disjoint union of graphs (a batch), from theirs."""
        nodes = np.cumsum([0] + [p.num_nodes for p in parts])
        nnz = np.cumsum([0] + [int(p.index.numel()) for p in parts])
        offsets = [p.offsets[:-1] + int(nnz[i]) for i, p in enumerate(parts)]
        return cls(
            torch.cat([*offsets, torch.tensor([int(nnz[-1])])]),
            torch.cat([p.index + int(nodes[i]) for i, p in enumerate(parts)]),
            torch.cat([p.weight for p in parts]),
            int(nodes[-1]),
        )


def normalized_adjacency(edge_index: np.ndarray, num_nodes: int) -> Adjacency:
    """The `Adjacency` of `edge_index` (int64 [2, E], any direction) over `num_nodes` nodes.
    Raises GraphInputError for an edge outside [0, num_nodes)."""
    n = int(num_nodes)
    edges = np.asarray(edge_index, dtype=np.int64).reshape(2, -1)  # [2, E]
    if edges.size and (int(edges.min()) < 0 or int(edges.max()) >= n):
        bad = np.flatnonzero(((edges < 0) | (edges >= n)).any(axis=0))
        raise GraphInputError(
            f"edge_index column {int(bad[0])} ({edges[:, bad[0]].tolist()}) names a node "
            f"outside [0, {n}); {bad.size} such column(s)"
        )
    src, dst = edges[:, edges[0] != edges[1]]  # self-loops give way to the single added one
    loops = np.arange(n, dtype=np.int64)  # [N]
    # Both directions and the diagonal as row-major keys row * N + col; sorted and deduplicated
    # they are the CSR entries in order (sort + mask: much faster than np.unique here).
    keys = np.concatenate([src * n + dst, dst * n + src, loops * (n + 1)])  # [2E + N]
    keys.sort()
    if keys.size > 1:
        keys = keys[np.concatenate([[True], keys[1:] != keys[:-1]])]  # [nnz]
    rows = keys // n if n else keys  # [nnz]
    cols = keys - rows * n  # [nnz]
    counts = np.bincount(rows, minlength=n)  # [N]: degree with the self-loop (Â is symmetric)
    dinv = counts.astype(np.float32) ** np.float32(-0.5)  # [N]; every degree is >= 1
    offsets = np.zeros(n + 1, dtype=np.int64)  # [N + 1]
    np.cumsum(counts, out=offsets[1:])
    weight = dinv[rows] * dinv[cols]  # [nnz]
    return Adjacency(torch.from_numpy(offsets), torch.from_numpy(cols), torch.from_numpy(weight), n)


def aggregate(y: Tensor, adj: Adjacency) -> Tensor:
    """Â @ y: y [N, F] → [N, F]."""
    return F.embedding_bag(
        adj.index,
        y,
        adj.offsets,
        mode="sum",
        per_sample_weights=adj.weight.to(y.dtype),
        include_last_offset=True,
    )


class GraphConv(nn.Module):
    """h' = Â (h W) + b: GCNConv with the normalization given (same parameter names)."""

    def __init__(self, d_in: int, d_out: int):
        super().__init__()
        self.lin = nn.Linear(d_in, d_out, bias=False)
        nn.init.xavier_uniform_(self.lin.weight)  # glorot, as GCNConv
        self.bias = nn.Parameter(torch.zeros(d_out))

    def forward(self, h: Tensor, adj: Adjacency) -> Tensor:
        """h: float [N, d_in], or int64 [N] indices of one-hot rows → [N, d_out]."""
        hw = F.embedding(h, self.lin.weight.t()) if h.dtype == torch.long else self.lin(h)
        return aggregate(hw, adj) + self.bias


class CECINet(nn.Module):
    """`layers` GraphConvs; all but the last are followed by BatchNorm1d, ReLU and dropout."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        widths = [config.num_labels] + [config.hidden] * (config.layers - 1) + [config.num_outputs]
        self.convs = nn.ModuleList(
            GraphConv(widths[i], widths[i + 1]) for i in range(config.layers)
        )
        self.norms = nn.ModuleList(nn.BatchNorm1d(config.hidden) for _ in range(config.layers - 1))

    def forward(self, labels: Tensor, adj: Adjacency) -> Tensor:
        """labels: int64 [N] input-label indices; adj: Â over the N nodes → logits [N, A]."""
        if not labels.numel():
            return torch.zeros(0, self.config.num_outputs)
        if int(labels.min()) < 0 or int(labels.max()) >= self.config.num_labels:
            bad = int(torch.nonzero((labels < 0) | (labels >= self.config.num_labels))[0])
            raise GraphInputError(
                f"labels[{bad}] = {int(labels[bad])} is outside [0, {self.config.num_labels})"
            )
        h = labels
        for i, conv in enumerate(self.convs):
            h = conv(h, adj)  # [N, hidden] (last layer: [N, num_outputs])
            if i < len(self.norms):
                h = F.dropout(F.relu(self.norms[i](h)), self.config.dropout, self.training)
        return h
