"""A fast, inference-only forward pass of an eval-mode `CECINet`, numerically equal to it.

`FastCECI.from_network(net)` folds every BatchNorm (running statistics) into the GCN layer
before it and turns the first layer's one-hot matmul into a lookup in its weight matrix. Each
layer then runs as `h = A @ (h W) + b` (or `(A @ h) W + b` when that is cheaper), with the
aggregation `A @ Y + b` done by one weighted `embedding_bag` over `aggregation(...)`: the
GCN-normalized adjacency D^-1/2 (A + I) D^-1/2 in bag form, built once per call (a caller can
build it once and reuse it). The reference PyG network stays the model for training and the
yardstick for tests. This module never imports torch_geometric: `FastCECI.from_state_dict`
folds a checkpoint's weights without it.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import Tensor

from model.data.encoding import EncodedGraph
from model.nn.config import ModelConfig

if TYPE_CHECKING:  # the network module imports torch_geometric; inference must not need it
    from model.nn.network import CECINet

__all__ = [
    "Aggregation",
    "FastCECI",
    "FastInferenceError",
    "FastLayer",
    "NormStats",
    "aggregate",
    "aggregation",
    "category_probs",
    "fast_predict",
    "set_torch_threads",
]


class FastInferenceError(ValueError):
    """The network or the graph arrays cannot go through the fast path; the message says why."""


def set_torch_threads(n: int) -> None:
    """Set torch's intra-op thread count (the service calls this from CECI_TORCH_THREADS)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise FastInferenceError(f"torch thread count must be an int >= 1, got {n!r}")
    torch.set_num_threads(n)


def _check_edges(edge_index: np.ndarray, num_nodes: int) -> np.ndarray:
    """int64 [2, E] edges with every endpoint in [0, num_nodes), or FastInferenceError."""
    edges = np.asarray(edge_index, dtype=np.int64).reshape(2, -1)  # [2, E]
    if edges.size and (int(edges.min()) < 0 or int(edges.max()) >= num_nodes):
        bad = np.flatnonzero(((edges < 0) | (edges >= num_nodes)).any(axis=0))
        raise FastInferenceError(
            f"edge_index column {int(bad[0])} ({edges[:, bad[0]].tolist()}) names a node "
            f"outside [0, {num_nodes}); {bad.size} such column(s)"
        )
    return edges


@dataclass(frozen=True, slots=True)
class Aggregation:
    """The GCN-normalized adjacency A = D^-1/2 (A + I) D^-1/2 [N, N] plus a bias, as weighted bags.

    Bag i lists row i of A (column index and weight, columns ascending) and then one slot with
    index N and weight 1. Summing `table[index] * weight` over bag i (`torch.embedding_bag`)
    gives row i of `A @ Y + b` for a table [N + 1, F] holding Y in rows 0..N-1 and b in row N:
    the sparse aggregation and the bias add in one pass over memory.
    """

    offsets: Tensor  # int32 (int64 if too large) [N + 1]: bag i is index[offsets[i]:offsets[i+1]]
    index: Tensor  # same dtype [nnz + N]: column of A, or N for the bias slot ending each bag
    weight: Tensor  # float32 [nnz + N]: A's value, or 1 for the bias slot
    num_nodes: int
    nnz: int  # stored entries of A (bias slots not counted)

    def dense(self) -> Tensor:
        """float32 [N, N]: A itself (for tests and inspection; O(N^2) memory)."""
        n = self.num_nodes
        counts = (self.offsets[1:] - self.offsets[:-1]).to(torch.int64)  # [N]: row nnz + 1
        rows = torch.repeat_interleave(torch.arange(n), counts)  # [nnz + N]
        index, weight = self.index.to(torch.int64), self.weight
        keep = index < n  # drop the bias slots
        out = torch.zeros(n, n + 1, dtype=torch.float32)
        out[rows[keep], index[keep]] = weight[keep]
        return out[:, :n]


def aggregation(edge_index: np.ndarray, num_nodes: int) -> Aggregation:
    """The `Aggregation` of `edge_index` (int64 [2, E], any direction) over `num_nodes` nodes.

    Same matrix as GCNConv's `gcn_norm` after `to_undirected`: duplicate edges count once,
    every node gets one self-loop of weight 1, and D is the degree including it.
    """
    n = int(num_nodes)
    if n < 0:
        raise FastInferenceError(f"num_nodes must be >= 0, got {n}")
    edges = _check_edges(edge_index, n)  # [2, E]
    src, dst = edges[0], edges[1]
    off_diag = src != dst  # [E]; self-loops are replaced by the single added one
    src, dst = src[off_diag], dst[off_diag]
    loops = np.arange(n, dtype=np.int64)  # [N]
    # Both directions of every edge plus the diagonal, as row-major keys row * N + col, sorted
    # into CSR order with duplicates dropped (sort + mask: much faster than np.unique here).
    keys = np.concatenate([src * n + dst, dst * n + src, loops * (n + 1)])  # [2E + N]
    keys.sort()
    if keys.size > 1:
        keys = keys[np.concatenate([[True], keys[1:] != keys[:-1]])]  # [nnz]
    rows = keys // n  # [nnz]
    cols = keys - rows * n  # [nnz]
    nnz = int(keys.size)
    counts = np.bincount(rows, minlength=n)  # [N]: degree with the self-loop (A is symmetric)
    dinv = counts.astype(np.float32) ** np.float32(-0.5)  # [N]; every degree is >= 1
    # int32 indices when they fit: embedding_bag's fbgemm kernel takes them without a copy.
    index_dtype = np.int32 if nnz + n < np.iinfo(np.int32).max else np.int64
    offsets = np.zeros(n + 1, dtype=index_dtype)  # [N + 1]
    np.cumsum(counts + 1, out=offsets[1:])
    slot = np.arange(nnz, dtype=np.int64) + rows  # [nnz]: rows before this one added a slot each
    index = np.full(nnz + n, n, dtype=index_dtype)  # [nnz + N]; bias slots keep index N
    index[slot] = cols
    weight = np.ones(nnz + n, dtype=np.float32)  # [nnz + N]
    weight[slot] = dinv[rows] * dinv[cols]
    return Aggregation(
        torch.from_numpy(offsets), torch.from_numpy(index), torch.from_numpy(weight), n, nnz
    )


# aten's inference-only embedding_bag: with int32 indices and per-sample weights in "sum" mode
# it runs fbgemm's vectorized kernel and skips the bookkeeping the autograd op keeps for backward.
_bag_sum = torch._embedding_bag_forward_only
_SUM = 0  # embedding_bag mode: sum


def aggregate(table: Tensor, agg: Aggregation, index: Tensor | None = None) -> Tensor:
    """float32 [N, F]: row i = sum over bag i of table[index[k]] * agg.weight[k].

    table: float32 [N + 1, F] holding Y and then b, for A @ Y + b. `index` (default
    `agg.index`, same dtype and length) looks bag entries up elsewhere, as the first layer does.
    """
    idx = agg.index if index is None else index
    out: Tensor = _bag_sum(table, idx, agg.offsets, False, _SUM, False, agg.weight, True, -1)[0]
    return out


@dataclass(frozen=True, slots=True)
class FastLayer:
    """One folded GCN layer: out = A @ (h @ weight) + bias, then ReLU when `relu`."""

    weight: Tensor  # float32 [in, out], contiguous (already transposed and BatchNorm-scaled)
    bias: Tensor  # float32 [out]
    relu: bool
    weight_first: bool  # multiply by `weight` before aggregating (not more FLOPs: in >= out)


BN_EPS = 1e-5  # BatchNorm1d's default eps, which CECINet uses


@dataclass(frozen=True, slots=True)
class NormStats:
    """A BatchNorm1d in eval mode: y = (x - mean) / sqrt(var + eps) * weight + bias."""

    mean: Tensor  # [out]
    var: Tensor  # [out]
    weight: Tensor | None  # [out]; None: 1
    bias: Tensor | None  # [out]; None: 0
    eps: float = BN_EPS


def _fold(conv_weight: Tensor, conv_bias: Tensor | None, norm: NormStats | None):
    """GCNConv lin.weight [out, in] and bias (+ BatchNorm) → (W [in, out], b [out]), float32."""
    w = conv_weight.detach().to(torch.float32).t()  # [in, out]
    out_dim = w.shape[1]
    zeros = torch.zeros(out_dim, dtype=torch.float32)  # [out]
    b = conv_bias.detach().to(torch.float32) if conv_bias is not None else zeros  # [out]
    if norm is not None:
        f32 = torch.float32
        gamma = norm.weight.detach().to(f32) if norm.weight is not None else zeros + 1  # [out]
        beta = norm.bias.detach().to(f32) if norm.bias is not None else zeros  # [out]
        scale = gamma / torch.sqrt(norm.var.detach().to(f32) + norm.eps)  # [out]
        w = w * scale  # [in, out]: column j scaled by scale[j]
        b = (b - norm.mean.detach().to(f32)) * scale + beta  # [out]
    return w.contiguous(), b.contiguous()


def _layers(
    convs: Sequence[tuple[Tensor, Tensor | None]], norms: Sequence[NormStats]
) -> list[FastLayer]:
    """Fold conv i with norm i (every conv but the last has one) into FastLayers."""
    if len(norms) != len(convs) - 1:
        raise FastInferenceError(
            f"expected {len(convs) - 1} BatchNorm layers for {len(convs)} convs, got {len(norms)}"
        )
    folded: list[FastLayer] = []
    for i, (weight, bias) in enumerate(convs):
        w, b = _fold(weight, bias, norms[i] if i < len(norms) else None)
        in_dim, out_dim = w.shape
        # Equal widths cost the same FLOPs either way; `A @ (h W)` adds the bias in the
        # aggregation's pass, so it is the order used then.
        folded.append(
            FastLayer(weight=w, bias=b, relu=i < len(norms), weight_first=in_dim >= out_dim)
        )
    return folded


class FastCECI:
    """Inference-only CECI forward pass over folded weights.

    Build with `from_network` (an eval-mode CECINet) or `from_state_dict` (a checkpoint's
    weights; needs no torch_geometric).
    """

    def __init__(self, first: FastLayer, layers: Sequence[FastLayer], num_labels: int):
        if first.weight.shape[0] != num_labels:
            raise FastInferenceError(
                f"first layer has {first.weight.shape[0]} input rows, expected {num_labels}"
            )
        self.first = first  # weight [num_labels, width]: row gather replaces the one-hot matmul
        self.layers = tuple(layers)
        self.num_labels = num_labels
        self.num_outputs = int((self.layers[-1] if self.layers else first).weight.shape[1])
        # [num_labels + 1, width]: W1's rows, then b1 (the row each bag's bias slot looks up)
        self._first_table = torch.cat([first.weight, first.bias[None]]).contiguous()

    @classmethod
    def from_network(cls, net: CECINet) -> FastCECI:
        """Fold an eval-mode `CECINet` (its BatchNorm running stats) into plain weights."""
        if net.training:
            raise FastInferenceError(
                "FastCECI needs the network in eval mode (BatchNorm running statistics, "
                "no dropout); call net.eval() first"
            )
        convs: list[tuple[Tensor, Tensor | None]] = []
        for i, conv in enumerate(net.convs):
            # CECINet normalizes once per forward (gcn_norm, self-loops added, improved=False)
            # or lets each GCNConv do it; either way the layer is A_hat @ (h W) + b.
            if getattr(conv, "improved", False):
                raise FastInferenceError(
                    f"convs[{i}]: the fast path implements GCNConv(improved=False) only"
                )
            weight = getattr(getattr(conv, "lin", None), "weight", None)  # [out, in]
            bias = getattr(conv, "bias", None)  # [out] or None
            if not isinstance(weight, Tensor) or not isinstance(bias, Tensor | None):
                raise FastInferenceError(
                    f"convs[{i}]: expected a GCNConv with `lin.weight` and `bias` tensors"
                )
            convs.append((weight, bias))
        norms: list[NormStats] = []
        for i, bn in enumerate(net.norms):
            if (
                not isinstance(bn, torch.nn.BatchNorm1d)
                or bn.running_mean is None
                or bn.running_var is None
            ):
                raise FastInferenceError(
                    f"norms[{i}]: expected BatchNorm1d with running statistics, "
                    f"got {type(bn).__name__}"
                )
            norms.append(NormStats(bn.running_mean, bn.running_var, bn.weight, bn.bias, bn.eps))
        folded = _layers(convs, norms)
        return cls(folded[0], folded[1:], net.config.num_labels)

    @classmethod
    def from_state_dict(
        cls,
        state: Mapping[str, Tensor],
        config: ModelConfig,
        eps: float = BN_EPS,
        strict: bool = False,
    ) -> FastCECI:
        """Fold a CECINet `state_dict()` (as a checkpoint stores it) built for `config`.

        Every missing key or wrongly shaped tensor is reported at once; with `strict`, so is
        every key CECINet would not have (as `load_state_dict(strict=True)` refuses them).
        """
        widths = [config.num_labels] + [config.hidden] * (config.layers - 1)
        widths.append(config.num_outputs)
        expected: dict[str, tuple[int, ...]] = {}
        for i in range(config.layers):
            expected[f"convs.{i}.lin.weight"] = (widths[i + 1], widths[i])
            expected[f"convs.{i}.bias"] = (widths[i + 1],)
        for i in range(config.layers - 1):
            for name in ("weight", "bias", "running_mean", "running_var"):
                expected[f"norms.{i}.{name}"] = (config.hidden,)
        problems = []
        for key, shape in expected.items():
            t = state.get(key)
            if not isinstance(t, Tensor):
                problems.append(f"{key}: missing")
            elif tuple(t.shape) != shape:
                problems.append(f"{key}: shape {tuple(t.shape)}, expected {shape}")
        if strict:
            allowed = expected.keys() | {
                f"norms.{i}.num_batches_tracked" for i in range(config.layers - 1)
            }
            problems += [f"{key!s}: unexpected key" for key in state if key not in allowed]
        if problems:
            raise FastInferenceError(
                f"state dict does not fit {config}: " + "; ".join(problems[:20])
            )
        convs = [
            (state[f"convs.{i}.lin.weight"], state[f"convs.{i}.bias"]) for i in range(config.layers)
        ]
        norms = [
            NormStats(
                state[f"norms.{i}.running_mean"],
                state[f"norms.{i}.running_var"],
                state[f"norms.{i}.weight"],
                state[f"norms.{i}.bias"],
                eps,
            )
            for i in range(config.layers - 1)
        ]
        folded = _layers(convs, norms)
        return cls(folded[0], folded[1:], config.num_labels)

    def logits(
        self, labels: np.ndarray, edge_index: np.ndarray, agg: Aggregation | None = None
    ) -> Tensor:
        """float32 [N, A] logits. labels: int64 [N]; edge_index: int64 [2, E] parent → child.

        Pass `agg` (from `aggregation(edge_index, N)`) to reuse a cached adjacency.
        """
        lab = np.asarray(labels, dtype=np.int64).reshape(-1)  # [N]
        n = lab.shape[0]
        if n and (int(lab.min()) < 0 or int(lab.max()) >= self.num_labels):
            bad = int(np.flatnonzero((lab < 0) | (lab >= self.num_labels))[0])
            raise FastInferenceError(
                f"labels[{bad}] = {int(lab[bad])} is outside [0, {self.num_labels})"
            )
        if agg is None:
            agg = aggregation(edge_index, n)
        elif agg.num_nodes != n:
            raise FastInferenceError(
                f"adjacency is ({agg.num_nodes}, {agg.num_nodes}), expected ({n}, {n})"
            )
        return self.forward_aggregation(torch.from_numpy(lab), agg)

    def forward_aggregation(self, labels: Tensor, agg: Aggregation) -> Tensor:
        """float32 [N, A] logits from int64 [N] labels (checked by the caller) and an aggregation."""
        n = agg.num_nodes
        with torch.inference_mode():
            if n == 0:
                return torch.zeros(0, self.num_outputs)
            # Layer 1: A @ onehot @ W1 + b1 = a bag sum straight over the rows of [W1; b1], each
            # column j of A looked up as labels[j] (the bias slot N as row num_labels).
            lookup = torch.cat([labels, torch.tensor([self.num_labels])]).to(agg.index.dtype)
            h = aggregate(self._first_table, agg, lookup.index_select(0, agg.index))  # [N, width]
            if self.first.relu:
                h.relu_()
            # width → (table [N + 1, width], its rows 0..N-1, its row N), reused across layers
            tables: dict[int, tuple[Tensor, Tensor, Tensor]] = {}
            for layer in self.layers:
                d_in, d_out = layer.weight.shape
                if layer.weight_first:  # A @ (h W) + b
                    views = tables.get(d_out)
                    if views is None:
                        t = torch.empty(n + 1, d_out)
                        views = tables[d_out] = (t, t[:n], t[n])
                    table, top, bias_row = views
                    torch.mm(h, layer.weight, out=top)  # rows 0..N-1: h W [N, out]
                    bias_row.copy_(layer.bias)  # row N: the bias each bag ends with
                    # Free h before the bag sum allocates its output, which can then take h's
                    # memory: a forward keeps two [N, width] buffers live, not three.
                    del h
                    h = aggregate(table, agg)  # [N, out]
                else:  # (A @ h) W + b: aggregate at the narrower input width
                    table = torch.cat([h, h.new_zeros(1, d_in)])  # [N + 1, in]; bias slot: 0
                    h = torch.addmm(layer.bias, aggregate(table, agg), layer.weight)
                if layer.relu:
                    h.relu_()
            return h

    def forward_encoded(self, enc: EncodedGraph) -> Tensor:
        """float32 [N, A] logits for an encoded graph (same inputs as `graph_data(enc)`)."""
        return self.logits(enc.labels, enc.edge_index)

    def probs(self, enc: EncodedGraph, cat_mask: Tensor) -> Tensor:
        """float32 [N, A] per-category distributions, as `model.nn.network.predict` returns."""
        logits = self.forward_encoded(enc)  # [N, A]
        with torch.inference_mode():
            category = torch.as_tensor(enc.category, dtype=torch.long)  # [N]
            return category_probs(logits, category, cat_mask)


def category_probs(logits: Tensor, category: Tensor, cat_mask: Tensor) -> Tensor:
    """Softmax of each node's logits within its own category's slice; 0 elsewhere.

    Equal to `model.nn.network.category_softmax` (tests check it), but written out with in-place
    ops: `torch.softmax` over rows this narrow is several times slower, and this module must
    not import torch_geometric. logits: [N, A]; category: int64 [N] (-1: none); cat_mask: bool
    [C, A]. Rows without a category are all 0.
    """
    has_cat = (category >= 0)[:, None]  # [N, 1]
    node_mask = cat_mask.index_select(0, category.clamp(min=0))  # [N, A]
    node_mask &= has_cat
    x = logits.masked_fill(~node_mask, float("-inf"))  # [N, A]
    row_max = x.amax(dim=1, keepdim=True)  # [N, 1]; -inf on rows without a category
    row_max.masked_fill_(~has_cat, 0.0)
    x.sub_(row_max).exp_()  # [N, A]: exp(-inf) = 0 outside the node's slice
    total = x.sum(dim=1, keepdim=True)  # [N, 1]; 0 on rows without a category
    return x.div_(total.clamp_(min=torch.finfo(x.dtype).tiny))


# Per-network cache for `fast_predict`: the folded copy and the tensor versions it was built from.
_CACHE: weakref.WeakKeyDictionary[CECINet, tuple[tuple[int, ...], FastCECI]] = (
    weakref.WeakKeyDictionary()
)


def _state_versions(net: CECINet) -> tuple[int, ...]:
    """In-place updates (optimizer steps, load_state_dict) bump these; a change means refold."""
    tensors = [*net.parameters(), *net.buffers()]
    return (int(net.training), *(t._version for t in tensors), *(id(t) for t in tensors))


def fast_predict(net: CECINet, enc: EncodedGraph, cat_mask: Tensor) -> Tensor:
    """Drop-in for `predict(net, graph_data(enc), cat_mask)`: float32 [N, A] distributions.

    Folds `net` once and reuses the result until its weights or buffers change.
    """
    versions = _state_versions(net)
    hit = _CACHE.get(net)
    if hit is None or hit[0] != versions:
        net.eval()
        versions = _state_versions(net)
        hit = (versions, FastCECI.from_network(net))
        _CACHE[net] = hit
    return hit[1].probs(enc, cat_mask)
