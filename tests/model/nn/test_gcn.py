"""The paper's GCN in plain torch: layer structure, the normalized adjacency, equality with
torch_geometric's GCNConv forward, equivariance, dropout and input checks."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch_geometric.nn import GCNConv
from torch_geometric.utils import to_undirected

from model.nn.config import ModelConfig
from model.nn.gcn import (
    Adjacency,
    CECINet,
    GraphConv,
    GraphInputError,
    aggregate,
    normalized_adjacency,
)
from model.paths import V1_CHECKPOINT
from model.taxonomy.taxonomy import load_taxonomy

TOL = 1e-5


def _dense(adj: Adjacency) -> torch.Tensor:
    """float32 [N, N]: the normalized adjacency as a dense matrix."""
    rows = torch.repeat_interleave(torch.arange(adj.num_nodes), adj.offsets.diff())
    out = torch.zeros(adj.num_nodes, adj.num_nodes)
    out[rows, adj.index] = adj.weight
    return out


def _random_net(config: ModelConfig, seed: int) -> CECINet:
    """Random weights and random, non-trivial BatchNorm running statistics and affine terms."""
    torch.manual_seed(seed)
    net = CECINet(config)
    with torch.no_grad():
        for conv in net.convs:
            conv.bias.uniform_(-0.5, 0.5)
        for bn in net.norms:
            assert isinstance(bn, torch.nn.BatchNorm1d)
            assert bn.running_mean is not None and bn.running_var is not None
            bn.running_mean.uniform_(-1.0, 1.0)
            bn.running_var.uniform_(0.2, 3.0)
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.5, 0.5)
    return net.eval()


def _edges(kind: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """int64 [2, E] of one shape: tree / building / forest / no edges / messy."""
    if kind == "no_edges":
        return np.zeros((2, 0), dtype=np.int64)
    if kind == "tree":  # parent of node i is a random earlier node
        child = np.arange(1, n)
        return np.stack([rng.integers(0, np.maximum(child, 1)), child])
    if kind == "building":  # node 0 → rooms → objects, like encode_graph's output
        rooms = np.arange(1, 1 + max(1, n // 8))
        objs = np.arange(rooms[-1] + 1, n)
        return np.concatenate(
            [
                np.stack([np.zeros_like(rooms), rooms]),
                np.stack([rng.choice(rooms, objs.size), objs]),
            ],
            axis=1,
        )
    if kind == "isolated":  # a tree over the first half; the rest have no edges
        child = np.arange(1, n // 2)
        return np.stack([rng.integers(0, np.maximum(child, 1)), child])
    assert kind == "messy"  # random pairs: duplicates, both directions and self-loops included
    e = np.stack([rng.integers(0, n, 2 * n), rng.integers(0, n, 2 * n)])
    return np.concatenate([e, e[:, :3], e[::-1, 3:6], [[0], [0]]], axis=1)


def _pyg_forward(net: CECINet, labels: torch.Tensor, edges: np.ndarray) -> torch.Tensor:
    """The same weights through torch_geometric's GCNConv (its own normalization and
    self-loops, over `to_undirected` edges), eval mode."""
    n = labels.numel()
    ei = to_undirected(torch.as_tensor(edges, dtype=torch.long), num_nodes=n)
    h = torch.nn.functional.one_hot(labels, net.config.num_labels).float()
    for i, conv in enumerate(net.convs):
        ref = GCNConv(conv.lin.in_features, conv.lin.out_features)
        ref.lin.weight.data.copy_(conv.lin.weight)
        assert ref.bias is not None
        ref.bias.data.copy_(conv.bias)
        h = ref(h, ei)
        if i < len(net.norms):
            h = torch.relu(net.norms[i](h))
    return h


CASES = [
    ("no_edges", 1),
    ("no_edges", 7),
    ("tree", 2),
    ("tree", 57),
    ("tree", 300),
    ("building", 9),
    ("building", 211),
    ("building", 1500),
    ("isolated", 33),
    ("messy", 4),
    ("messy", 90),
    ("messy", 400),
]


@pytest.mark.parametrize(("kind", "n"), CASES)
@pytest.mark.parametrize(
    "config", [ModelConfig(), ModelConfig(layers=1), ModelConfig(layers=3, hidden=8)]
)
def test_forward_equals_torch_geometric_gcnconv(kind: str, n: int, config: ModelConfig) -> None:
    net = _random_net(config, seed=n)
    rng = np.random.default_rng(n * 31 + len(kind))
    edges = _edges(kind, n, rng)
    labels = torch.as_tensor(rng.integers(0, 48, n))
    with torch.no_grad():
        got = net(labels, normalized_adjacency(edges, n))
        ref = _pyg_forward(net, labels, edges)
    assert got.shape == ref.shape == (n, 12)
    assert torch.allclose(got, ref, atol=TOL, rtol=0), (got - ref).abs().max()


def test_the_shipped_v1_weights_equal_torch_geometric() -> None:
    from model.nn.checkpoint import load_checkpoint

    net = load_checkpoint(V1_CHECKPOINT, load_taxonomy()).model
    assert isinstance(net, CECINet)
    rng = np.random.default_rng(0)
    for kind, n in [("building", 211), ("messy", 30)]:
        edges = _edges(kind, n, rng)
        labels = torch.as_tensor(rng.integers(0, 48, n))
        with torch.no_grad():
            got, ref = net(labels, normalized_adjacency(edges, n)), _pyg_forward(net, labels, edges)
        assert torch.allclose(got, ref, atol=TOL, rtol=0), kind


@pytest.mark.parametrize("layers", [1, 3, 9])
def test_layer_stack_has_graph_convs_and_norms_between(layers: int) -> None:
    net = CECINet(ModelConfig(hidden=8, layers=layers))
    assert len(net.convs) == layers and all(isinstance(c, GraphConv) for c in net.convs)
    assert len(net.norms) == layers - 1
    assert net.convs[0].lin.in_features == 48 and net.convs[-1].lin.out_features == 12
    assert {"convs.0.lin.weight", "convs.0.bias"} <= set(net.state_dict())  # GCNConv's names


def test_adjacency_is_symmetric_gcn_normalization() -> None:
    # 0 → 1, 0 → 2, with a duplicate 0 → 1 and a reversed 1 → 0; node 3 isolated.
    adj = normalized_adjacency(np.array([[0, 0, 0, 1], [1, 2, 1, 0]]), 4)
    a_hat = torch.tensor(
        [[1, 1, 1, 0], [1, 1, 0, 0], [1, 0, 1, 0], [0, 0, 0, 1]], dtype=torch.float32
    )
    dinv = a_hat.sum(1).rsqrt()
    assert torch.allclose(_dense(adj), dinv[:, None] * a_hat * dinv[None, :], atol=1e-7)
    assert adj.offsets.tolist() == [0, 3, 5, 7, 8]  # CSR: row i's columns ascending
    assert adj.index.tolist() == [0, 1, 2, 0, 1, 0, 2, 3]
    y = torch.randn(4, 5)
    assert torch.allclose(aggregate(y, adj), _dense(adj) @ y, atol=1e-6)


def test_union_is_the_block_diagonal_adjacency() -> None:
    a = normalized_adjacency(np.array([[0, 0], [1, 2]]), 3)
    b = normalized_adjacency(np.array([[1], [0]]), 2)
    both = Adjacency.union([a, b])
    assert both.num_nodes == 5
    assert torch.equal(_dense(both), torch.block_diag(_dense(a), _dense(b)))


def test_empty_graph_gives_no_rows() -> None:
    adj = normalized_adjacency(np.zeros((2, 0), dtype=np.int64), 0)
    assert adj.offsets.tolist() == [0] and adj.index.numel() == 0
    out = CECINet(ModelConfig(hidden=8)).eval()(torch.zeros(0, dtype=torch.long), adj)
    assert out.shape == (0, 12)


def test_forward_is_permutation_equivariant() -> None:
    rng = np.random.default_rng(3)
    n = 40
    edges, labels = _edges("building", n, rng), torch.as_tensor(rng.integers(0, 48, n))
    net = _random_net(ModelConfig(hidden=8), seed=0)
    perm = torch.randperm(n, generator=torch.Generator().manual_seed(1))
    inv = torch.argsort(perm).numpy()
    with torch.no_grad():
        out = net(labels, normalized_adjacency(edges, n))
        out_perm = net(labels[perm], normalized_adjacency(inv[edges], n))
    assert torch.allclose(out[perm], out_perm, atol=1e-6)


def test_dropout_acts_only_in_training_mode() -> None:
    rng = np.random.default_rng(4)
    edges, labels = _edges("building", 30, rng), torch.as_tensor(rng.integers(0, 48, 30))
    adj = normalized_adjacency(edges, 30)
    torch.manual_seed(0)
    net = CECINet(ModelConfig(hidden=16, dropout=0.5))
    net.eval()
    assert torch.equal(net(labels, adj), net(labels, adj))
    net.train()
    assert not torch.equal(net(labels, adj), net(labels, adj))


def test_the_aggregation_has_gradients() -> None:
    net = CECINet(ModelConfig(hidden=8)).train()
    adj = normalized_adjacency(np.array([[0, 0], [1, 2]]), 3)
    net(torch.tensor([0, 5, 7]), adj).sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())


def test_edge_outside_graph_is_rejected_naming_column() -> None:
    with pytest.raises(GraphInputError, match=r"column 1 \(\[0, 5\]\).*\[0, 3\)"):
        normalized_adjacency(np.array([[0, 0], [1, 5]]), 3)


def test_label_outside_vocabulary_is_rejected() -> None:
    adj = normalized_adjacency(np.array([[0], [1]]), 2)
    with pytest.raises(GraphInputError, match=r"labels\[1\] = 48 is outside \[0, 48\)"):
        CECINet(ModelConfig(hidden=8)).eval()(torch.tensor([0, 48]), adj)
