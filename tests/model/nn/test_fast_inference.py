"""FastCECI equals the reference torch_geometric CECINet (eval mode) on every output."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from model.data.encoding import EncodedGraph
from model.nn.config import ModelConfig
from model.nn.fast_inference import (
    FastCECI,
    FastInferenceError,
    aggregate,
    aggregation,
    fast_predict,
    set_torch_threads,
)
from model.nn.network import CECINet, category_mask, graph_data, one_hot_labels, predict
from model.paths import V1_CHECKPOINT
from model.taxonomy.taxonomy import load_taxonomy

TOL = 1e-5
NUM_CATEGORIES = 4  # the mask below splits 12 outputs into 4 categories of 3


def _mask(num_outputs: int) -> torch.Tensor:
    step = num_outputs // NUM_CATEGORIES
    return category_mask([slice(c * step, (c + 1) * step) for c in range(NUM_CATEGORIES)], 12)


def _random_net(config: ModelConfig, seed: int) -> CECINet:
    """Random weights and random, non-trivial BatchNorm running statistics and affine terms."""
    torch.manual_seed(seed)
    net = CECINet(config)
    with torch.no_grad():
        for conv in net.convs:
            assert isinstance(conv.bias, torch.Tensor)
            conv.bias.uniform_(-0.5, 0.5)
        for bn in net.norms:
            assert isinstance(bn, torch.nn.BatchNorm1d)
            assert bn.running_mean is not None and bn.running_var is not None
            bn.running_mean.uniform_(-1.0, 1.0)
            bn.running_var.uniform_(0.2, 3.0)
            bn.weight.uniform_(0.5, 1.5)
            bn.bias.uniform_(-0.5, 0.5)
    return net.eval()


def _encoded(labels: np.ndarray, edges: np.ndarray, category: np.ndarray) -> EncodedGraph:
    n = labels.shape[0]
    return EncodedGraph(
        node_ids=[f"n{i}" for i in range(n)],
        labels=labels.astype(np.int64),
        edge_index=edges.astype(np.int64).reshape(2, -1),
        category=category.astype(np.int64),
        room=np.full(n, -1, dtype=np.int64),
    )


def _graph(kind: str, n: int, seed: int) -> EncodedGraph:
    """A random graph of one shape: tree / building / forest / no edges / isolated / messy."""
    rng = np.random.default_rng(seed)
    labels = rng.integers(0, 48, n)
    category = rng.integers(-1, NUM_CATEGORIES, n)
    if kind == "no_edges":
        edges = np.zeros((2, 0))
    elif kind == "tree":  # parent of node i is a random earlier node
        child = np.arange(1, n)
        edges = np.stack([rng.integers(0, np.maximum(child, 1)), child])
    elif kind == "building":  # node 0 → rooms → objects, like encode_graph's output
        rooms = np.arange(1, 1 + max(1, n // 8))
        objs = np.arange(rooms[-1] + 1, n)
        edges = np.concatenate(
            [
                np.stack([np.zeros_like(rooms), rooms]),
                np.stack([rng.choice(rooms, objs.size), objs]),
            ],
            axis=1,
        )
    elif kind == "isolated":  # a tree over the first half; the rest have no edges
        child = np.arange(1, n // 2)
        edges = np.stack([rng.integers(0, np.maximum(child, 1)), child])
    elif kind == "messy":  # random pairs: duplicates, both directions and self-loops included
        e = 2 * n
        edges = np.stack([rng.integers(0, n, e), rng.integers(0, n, e)])
        edges = np.concatenate([edges, edges[:, :3], edges[::-1, 3:6], [[0], [0]]], axis=1)
    else:
        raise AssertionError(kind)
    return _encoded(labels, edges, category)


CASES = [
    ("no_edges", 1),
    ("no_edges", 7),
    ("tree", 2),
    ("tree", 3),
    ("tree", 10),
    ("tree", 57),
    ("tree", 300),
    ("building", 9),
    ("building", 40),
    ("building", 211),
    ("building", 1500),
    ("isolated", 6),
    ("isolated", 33),
    ("isolated", 120),
    ("messy", 4),
    ("messy", 25),
    ("messy", 90),
    ("messy", 400),
    ("tree", 1),
    ("building", 2),
]


@pytest.fixture(scope="module")
def net() -> CECINet:
    return _random_net(ModelConfig(), seed=0)


@pytest.mark.parametrize(("kind", "n"), CASES)
def test_logits_and_probs_match_reference(net: CECINet, kind: str, n: int) -> None:
    enc = _graph(kind, n, seed=n * 31 + len(kind))
    fast = FastCECI.from_network(net)
    data = graph_data(enc)
    with torch.no_grad():
        ref = net(one_hot_labels(data.labels, 48), data.edge_index)  # [N, 12]
    got = fast.forward_encoded(enc)  # [N, 12]
    assert got.shape == ref.shape == (n, 12)
    assert torch.allclose(got, ref, atol=TOL, rtol=0), (got - ref).abs().max()
    mask = _mask(12)
    ref_p = predict(net, data, mask)
    got_p = fast.probs(enc, mask)
    assert torch.allclose(got_p, ref_p, atol=TOL, rtol=0), (got_p - ref_p).abs().max()


@pytest.mark.parametrize(
    "config",
    [
        ModelConfig(layers=1),  # the one-hot layer is also the output layer
        ModelConfig(layers=3, hidden=8),  # last layer widens 8 → 12: aggregate before W
        ModelConfig(layers=4, hidden=128),
    ],
)
def test_other_shapes_match_reference(config: ModelConfig) -> None:
    net = _random_net(config, seed=3)
    enc = _graph("building", 64, seed=5)
    data = graph_data(enc)
    with torch.no_grad():
        ref = net(one_hot_labels(data.labels, 48), data.edge_index)  # [N, 12]
    got = FastCECI.from_network(net).logits(enc.labels, enc.edge_index)
    assert torch.allclose(got, ref, atol=TOL, rtol=0), (got - ref).abs().max()


def test_previous_shipped_checkpoint_matches_reference() -> None:
    """The v1 GCN (`ceci_v1.pt`, the previous shipped model)."""
    if not V1_CHECKPOINT.is_file():
        pytest.skip(f"{V1_CHECKPOINT} not present")
    from model.nn.checkpoint import load_checkpoint

    tax = load_taxonomy()
    ckpt_net = load_checkpoint(V1_CHECKPOINT, tax).model
    assert isinstance(ckpt_net, CECINet)
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    fast = FastCECI.from_network(ckpt_net)
    raw = torch.load(V1_CHECKPOINT, map_location="cpu", weights_only=True)
    from_file = FastCECI.from_state_dict(raw["model"], ModelConfig(**raw["config"]))
    for kind, n in [("building", 211), ("tree", 40), ("no_edges", 1), ("messy", 30)]:
        enc = _graph(kind, n, seed=n)
        enc.labels = enc.labels % ckpt_net.config.num_labels
        enc.category = np.where(enc.category < 0, -1, enc.category % len(tax.output_slices))
        data = graph_data(enc)
        with torch.no_grad():
            ref = ckpt_net(one_hot_labels(data.labels, ckpt_net.config.num_labels), data.edge_index)
        got = fast.forward_encoded(enc)
        assert torch.allclose(got, ref, atol=TOL, rtol=0), (kind, (got - ref).abs().max())
        assert torch.equal(from_file.forward_encoded(enc), got)
        got_p, ref_p = fast.probs(enc, mask), predict(ckpt_net, data, mask)
        assert torch.allclose(got_p, ref_p, atol=TOL, rtol=0), (kind, (got_p - ref_p).abs().max())


def test_aggregation_is_symmetric_gcn_normalization() -> None:
    # 0 → 1, 0 → 2, with a duplicate 0 → 1 and a reversed 1 → 0; node 3 isolated.
    agg = aggregation(np.array([[0, 0, 0, 1], [1, 2, 1, 0]]), 4)
    a_hat = torch.tensor(
        [[1, 1, 1, 0], [1, 1, 0, 0], [1, 0, 1, 0], [0, 0, 0, 1]], dtype=torch.float32
    )
    dinv = a_hat.sum(1).rsqrt()
    expected = dinv[:, None] * a_hat * dinv[None, :]
    assert torch.allclose(agg.dense(), expected, atol=1e-7)
    assert agg.nnz == 8
    # Each bag: row i's columns ascending, then the bias slot (index N = 4, weight 1).
    assert agg.offsets.tolist() == [0, 4, 7, 10, 12]
    assert agg.index.tolist() == [0, 1, 2, 4, 0, 1, 4, 0, 2, 4, 3, 4]
    assert agg.weight[[3, 6, 9, 11]].tolist() == [1.0] * 4


def test_aggregation_adds_bias_in_the_same_pass() -> None:
    agg = aggregation(np.array([[0, 0, 2], [1, 2, 3]]), 4)
    y = torch.randn(4, 5)
    b = torch.randn(5)
    table = torch.cat([y, b[None]])  # [N + 1, 5]: Y, then the bias row
    assert torch.allclose(aggregate(table, agg), agg.dense() @ y + b, atol=1e-6)


def test_aggregation_of_empty_graph_is_empty() -> None:
    agg = aggregation(np.zeros((2, 0), dtype=np.int64), 0)
    assert agg.num_nodes == 0 and agg.nnz == 0
    assert agg.offsets.tolist() == [0] and agg.index.numel() == 0


def test_cached_aggregation_gives_same_logits(net: CECINet) -> None:
    enc = _graph("building", 50, seed=1)
    fast = FastCECI.from_network(net)
    agg = aggregation(enc.edge_index, enc.num_nodes)
    assert torch.equal(fast.logits(enc.labels, enc.edge_index, agg), fast.forward_encoded(enc))


def test_edge_outside_graph_is_rejected_naming_column() -> None:
    with pytest.raises(FastInferenceError, match=r"column 1 \(\[0, 5\]\).*\[0, 3\)"):
        aggregation(np.array([[0, 0], [1, 5]]), 3)


def test_label_outside_vocabulary_is_rejected(net: CECINet) -> None:
    with pytest.raises(FastInferenceError, match=r"labels\[1\] = 48 is outside \[0, 48\)"):
        FastCECI.from_network(net).logits(np.array([0, 48]), np.array([[0], [1]]))


def test_wrong_size_aggregation_is_rejected(net: CECINet) -> None:
    agg = aggregation(np.zeros((2, 0), dtype=np.int64), 3)
    with pytest.raises(FastInferenceError, match=r"\(3, 3\), expected \(2, 2\)"):
        FastCECI.from_network(net).logits(np.array([0, 1]), np.zeros((2, 0)), agg)


def test_training_mode_network_is_rejected() -> None:
    train_net = CECINet(ModelConfig()).train()
    with pytest.raises(FastInferenceError, match="eval mode"):
        FastCECI.from_network(train_net)


def test_fast_predict_refolds_after_weights_change() -> None:
    net = _random_net(ModelConfig(), seed=7)
    enc = _graph("building", 30, seed=2)
    mask = _mask(12)
    first = fast_predict(net, enc, mask)
    assert torch.allclose(first, predict(net, graph_data(enc), mask), atol=TOL)
    net.load_state_dict(_random_net(ModelConfig(), seed=8).state_dict())
    second = fast_predict(net, enc, mask)
    assert not torch.allclose(first, second, atol=TOL)
    assert torch.allclose(second, predict(net, graph_data(enc), mask), atol=TOL)


def test_set_torch_threads_sets_and_validates() -> None:
    before = torch.get_num_threads()
    try:
        set_torch_threads(1)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(FastInferenceError, match=">= 1"):
        set_torch_threads(0)


@pytest.mark.parametrize("config", [ModelConfig(), ModelConfig(layers=3, hidden=8)])
def test_from_state_dict_matches_from_network(config: ModelConfig) -> None:
    net = _random_net(config, seed=11)
    enc = _graph("building", 40, seed=4)
    by_state = FastCECI.from_state_dict(net.state_dict(), config).forward_encoded(enc)
    by_net = FastCECI.from_network(net).forward_encoded(enc)
    assert torch.equal(by_state, by_net)


def test_from_state_dict_reports_every_bad_key() -> None:
    config = ModelConfig(hidden=16)
    state = dict(_random_net(config, seed=0).state_dict())
    del state["convs.3.bias"]
    state["norms.0.running_var"] = torch.ones(5)
    with pytest.raises(FastInferenceError) as info:
        FastCECI.from_state_dict(state, config)
    assert "convs.3.bias: missing" in str(info.value)
    assert "norms.0.running_var: shape (5,), expected (16,)" in str(info.value)


def test_fast_inference_imports_no_torch_geometric() -> None:
    code = "import sys, model.nn.fast_inference; print('torch_geometric' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "False"
