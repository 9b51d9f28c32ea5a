"""The CECI network: layer structure, output shape, per-category softmax, equivariance."""

from __future__ import annotations

import pytest
import torch
from torch_geometric.nn import GCNConv

from model.nn.config import ModelConfig
from model.nn.network import (
    CECINet,
    category_mask,
    category_softmax,
    graph_data,
    one_hot_labels,
    predict,
)
from tests.model import tiny_scenes as fx


@pytest.mark.parametrize("layers", [1, 3, 9])
def test_layer_stack_has_gcn_layers_and_norms_between(layers: int) -> None:
    net = CECINet(ModelConfig(hidden=8, layers=layers))
    assert len(net.convs) == layers
    assert all(isinstance(c, GCNConv) for c in net.convs)
    assert len(net.norms) == layers - 1
    assert net.convs[0].in_channels == 48
    assert net.convs[-1].out_channels == 12


def test_default_config_is_the_papers_nine_layers() -> None:
    assert ModelConfig().layers == 9


@pytest.mark.parametrize("num_nodes", [3, 7])
def test_forward_returns_logits_per_node(num_nodes: int) -> None:
    net = CECINet(ModelConfig(hidden=8)).eval()
    x = one_hot_labels(torch.arange(num_nodes) % 48, 48)  # [N, 48]
    edge_index = torch.tensor([[0] * (num_nodes - 1), list(range(1, num_nodes))])
    out = net(x, torch.cat([edge_index, edge_index.flip(0)], dim=1))
    assert out.shape == (num_nodes, 12)


@pytest.mark.parametrize(
    ("categories", "expected_nonzero"),
    [([0, 1, 2, 3], [3, 3, 3, 3]), ([-1, 0, -1], [0, 3, 0])],
)
def test_category_softmax_normalizes_within_own_slice(
    categories: list[int], expected_nonzero: list[int]
) -> None:
    tax = fx.taxonomy()
    slices = list(tax.output_slices.values())
    mask = category_mask(slices, tax.num_outputs)
    logits = torch.randn(
        len(categories), tax.num_outputs, generator=torch.Generator().manual_seed(0)
    )
    probs = category_softmax(logits, torch.tensor(categories), mask)
    assert (probs > 0).sum(1).tolist() == expected_nonzero
    for i, c in enumerate(categories):
        if c >= 0:
            assert float(probs[i, slices[c]].sum()) == pytest.approx(1.0, abs=1e-6)
            assert float(probs[i].sum()) == pytest.approx(1.0, abs=1e-6)
        else:
            assert float(probs[i].abs().sum()) == 0.0


def test_graph_data_makes_contains_edges_undirected() -> None:
    tax = fx.taxonomy()
    enc = fx.encode(fx.scene(["office"], 0), tax, fx.raw_mapping(tax), "s")
    data = graph_data(enc)
    edges = {tuple(e) for e in data.edge_index.t().tolist()}
    for s, d in enc.edge_index.T.tolist():
        assert (s, d) in edges and (d, s) in edges
    assert len(edges) == 2 * enc.edge_index.shape[1]


def test_predict_is_permutation_equivariant() -> None:
    tax = fx.taxonomy()
    enc = fx.encode(fx.scene(["office", "bathroom"], 3), tax, fx.raw_mapping(tax), "s")
    torch.manual_seed(0)
    net = CECINet(ModelConfig(hidden=8))
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    data = graph_data(enc)
    perm = torch.randperm(data.num_nodes, generator=torch.Generator().manual_seed(1))
    inv = torch.argsort(perm)
    permuted = data.clone()
    permuted.labels = data.labels[perm]
    permuted.category = data.category[perm]
    permuted.edge_index = inv[data.edge_index]
    out, out_perm = predict(net, data, mask), predict(net, permuted, mask)
    assert torch.allclose(out[perm], out_perm, atol=1e-6)


def test_dropout_acts_only_in_training_mode() -> None:
    tax = fx.taxonomy()
    enc = fx.encode(fx.scene(["kitchen", "living room"], 4), tax, fx.raw_mapping(tax), "s")
    data = graph_data(enc)
    torch.manual_seed(0)
    net = CECINet(ModelConfig(hidden=16, dropout=0.5))
    x = one_hot_labels(data.labels, 48)
    net.eval()
    assert torch.equal(net(x, data.edge_index), net(x, data.edge_index))
    net.train()
    assert not torch.equal(net(x, data.edge_index), net(x, data.edge_index))
