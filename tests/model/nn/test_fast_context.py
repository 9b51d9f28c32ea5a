"""FastContextNet equals the reference ContextNet (eval mode) on every output, within 1e-5."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch

from model.data.encoding import EncodedGraph
from model.data.synthetic import SyntheticConfig, generate_building
from model.nn.config import ContextConfig
from model.nn.context import ContextNet, LabelLayout, reference_outputs
from model.nn.fast_context import FastContextError, FastContextNet, expected_state_shapes
from model.nn.network import category_mask
from model.taxonomy.raw_mapping import load_raw_mapping
from model.taxonomy.taxonomy import load_taxonomy

TOL = 1e-5


def _random_net(config: ContextConfig, seed: int) -> ContextNet:
    """Random weights, biases and non-trivial calibration maps."""
    torch.manual_seed(seed)
    net = ContextNet(config)
    with torch.no_grad():
        for p in net.parameters():
            p.uniform_(-0.6, 0.6)
        for name in ("success", "room"):
            getattr(net, f"{name}_scale").uniform_(0.5, 1.5)
            getattr(net, f"{name}_shift").uniform_(-0.5, 0.5)
    return net.eval()


def _fast_outputs(fast: FastContextNet, enc: EncodedGraph, layout: LabelLayout, mask: torch.Tensor):  # type: ignore[no-untyped-def]
    res = fast.forward_encoded(enc, layout)
    x = res.inputs
    n, a = enc.num_nodes, fast.num_outputs
    out = {k: np.zeros((n, a), np.float32) for k in ("distribution", "success", "room")}
    m = mask.index_select(0, torch.as_tensor(x.obj_cat))
    z = res.distribution.masked_fill(~m, float("-inf"))
    out["distribution"][x.obj_rows] = torch.softmax(z, 1).masked_fill(~m, 0).numpy()
    out["success"][x.obj_rows] = (torch.sigmoid(res.success) * m).numpy()
    out["room"][x.room_rows] = torch.sigmoid(res.room).numpy()
    return out


@pytest.mark.parametrize(("nodes", "seed"), [(40, 0), (300, 1), (2_000, 2)])
@pytest.mark.parametrize(
    ("unknown", "class_type_term", "composite"),
    [("drop", False, False), ("input", False, False), ("drop", True, False), ("drop", True, True)],
)
def test_fast_equals_reference_on_synthetic_buildings(
    nodes: int, seed: int, unknown: str, class_type_term: bool, composite: bool
) -> None:
    tax = load_taxonomy()
    mapping = load_raw_mapping(taxonomy=tax)
    from model.data.encoding import encode_graph

    graph = generate_building(SyntheticConfig.for_nodes(nodes, seed=seed), tax)
    enc = encode_graph(graph, tax, mapping)
    rng = np.random.default_rng(seed)
    is_room = enc.labels == tax.label_index()["room"]
    enc.room_label = np.where(is_room, rng.integers(-1, 10, enc.num_nodes), -1)
    if composite:  # about a third of the rooms get 1-3 further types (-1 pads the rest)
        extra = rng.integers(-1, 10, (enc.num_nodes, 3))
        extra[rng.random(enc.num_nodes) < 0.67] = -1
        enc.room_label_extra = np.where(is_room[:, None], extra, -1)
    cfg = ContextConfig(
        hidden=24, unknown=unknown, class_type_term=class_type_term, composite_room_types=composite
    )
    net = _random_net(cfg, seed)
    layout = LabelLayout.of(tax)
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    ref = reference_outputs(net, enc, layout, mask)
    for fast in (
        FastContextNet.from_network(net),
        FastContextNet.from_state_dict(net.state_dict(), cfg, strict=True),
    ):
        got = _fast_outputs(fast, enc, layout, mask)
        for key in ref:
            assert np.abs(got[key] - ref[key]).max() <= TOL, key


@pytest.mark.parametrize("class_type_term", [False, True])
def test_graphs_without_objects_rooms_or_buildings(class_type_term: bool) -> None:
    tax = load_taxonomy()
    cfg = ContextConfig(hidden=8, class_type_term=class_type_term)
    net = _random_net(cfg, 3)
    layout = LabelLayout.of(tax)
    idx = tax.label_index()
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    cases = [
        (np.array([idx["building"], idx["room"]]), np.array([[0], [1]])),  # no object
        (np.array([idx["chair"], idx["fabric"]]), np.zeros((2, 0))),  # no room, no building
        (np.zeros(0), np.zeros((2, 0))),  # nothing
    ]
    for labels, edges in cases:
        n = len(labels)
        enc = EncodedGraph(
            node_ids=[f"n{i}" for i in range(n)],
            labels=labels.astype(np.int64),
            edge_index=edges.astype(np.int64),
            category=np.array(
                [0 if lab == idx["chair"] else 1 if lab == idx["fabric"] else -1 for lab in labels],
                dtype=np.int64,
            ),
            room=np.full(n, -1, dtype=np.int64),
        )
        ref = reference_outputs(net, enc, layout, mask)
        got = _fast_outputs(FastContextNet.from_network(net), enc, layout, mask)
        for key in ref:
            assert np.abs(got[key] - ref[key]).max(initial=0) <= TOL, key


def test_state_dict_problems_are_listed_at_once() -> None:
    cfg = ContextConfig(hidden=8)
    state = ContextNet(cfg).state_dict()
    assert set(state) == set(expected_state_shapes(cfg))
    state.pop("room_head.bias")
    state["building.weight"] = torch.zeros(3, 3)
    state["extra"] = torch.zeros(1)
    with pytest.raises(FastContextError) as info:
        FastContextNet.from_state_dict(state, cfg, strict=True)
    msg = str(info.value)
    assert "room_head.bias: missing" in msg and "building.weight: shape (3, 3)" in msg
    assert "extra: unexpected key" in msg
    bad = ContextNet(cfg).state_dict()
    bad["object_hidden.weight"][0, 0] = float("nan")
    with pytest.raises(FastContextError, match="not finite"):
        FastContextNet.from_state_dict(bad, cfg)


def test_fast_path_imports_no_torch_geometric() -> None:
    code = (
        "import sys\n"
        "from model.nn.fast_context import FastContextNet\n"
        "print('torch_geometric' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_shipped_checkpoint_matches_reference() -> None:
    from model.data.encoding import encode_graph
    from model.nn.checkpoint import load_checkpoint
    from model.paths import DEFAULT_CHECKPOINT

    tax = load_taxonomy()
    ckpt = load_checkpoint(DEFAULT_CHECKPOINT, tax)
    assert isinstance(ckpt.model, ContextNet) and isinstance(ckpt.config, ContextConfig)
    fast = FastContextNet.from_state_dict(ckpt.state, ckpt.config, strict=True)
    layout = LabelLayout.of(tax)
    mask = category_mask(list(tax.output_slices.values()), tax.num_outputs)
    mapping = load_raw_mapping(taxonomy=tax)
    for nodes in (50, 400):
        graph = generate_building(SyntheticConfig.for_nodes(nodes, seed=nodes), tax)
        enc = encode_graph(graph, tax, mapping)
        ref = reference_outputs(ckpt.model, enc, layout, mask)
        got = _fast_outputs(fast, enc, layout, mask)
        for key in ref:
            assert np.abs(got[key] - ref[key]).max() <= TOL, key
