"""Object-level reference estimators, fitted on training graphs only: `ClassPrior`,
`RoomContext` (regressions on log(1 + count) of the classes in the node's room) and
`RoomTypeReference` (per class and room type). Each gives float64 [N, A] distributions
(`predict_graph`) and success probabilities (`success_graph`)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np
import torch
from scipy.special import expit, softmax

from model.data.encoding import EncodedGraph
from model.taxonomy.taxonomy import Taxonomy


def _labelled(enc: EncodedGraph) -> np.ndarray:
    """Row indices of nodes with ground truth and a category."""
    if enc.has_target is None:
        return np.zeros(0, dtype=np.int64)
    return np.flatnonzero(enc.has_target & (enc.category >= 0))


def uniform_rows(enc: EncodedGraph, taxonomy: Taxonomy) -> np.ndarray:
    """float64 [N, A]: the uniform distribution over each node's category slice."""
    slices = list(taxonomy.output_slices.values())
    out = np.zeros((enc.num_nodes, taxonomy.num_outputs))
    for i, c in enumerate(enc.category.tolist()):
        if c >= 0:
            s = slices[c]
            out[i, s] = 1.0 / (s.stop - s.start)
    return out


def room_class_counts(enc: EncodedGraph, num_classes: int) -> np.ndarray:
    """float64 [N, num_classes]: per node, how many objects of each class share its room."""
    per_room = np.zeros((enc.num_nodes, num_classes))  # [N rooms-as-rows, classes]
    is_obj = (enc.room >= 0) & (enc.labels < num_classes)
    np.add.at(per_room, (enc.room[is_obj], enc.labels[is_obj]), 1.0)
    out = np.zeros((enc.num_nodes, num_classes))
    has_room = enc.room >= 0
    out[has_room] = per_room[enc.room[has_room]]
    return out


def room_types_of(enc: EncodedGraph) -> list[str]:
    """Per node, the HM3D room-type vote of its room ("" if none or unknown)."""
    if enc.room_type is None:
        return [""] * enc.num_nodes
    return [enc.room_type[r] if r >= 0 else "" for r in enc.room.tolist()]


def _binary(target: np.ndarray) -> np.ndarray:
    return (target > 0).astype(np.float64)


def _group_rates(
    graphs: Sequence[EncodedGraph], num_outputs: int, keys: Callable[[EncodedGraph], list]
) -> tuple[dict, dict]:
    """Per key of the labelled nodes: the mean target [A] and the affordance frequencies [A]."""
    sums: dict = {}
    hits: dict = {}
    counts: dict = defaultdict(int)
    for g in graphs:
        assert g.target is not None
        node_keys = keys(g)
        for i in _labelled(g).tolist():
            k = node_keys[i]
            sums[k] = sums.get(k, np.zeros(num_outputs)) + g.target[i]
            hits[k] = hits.get(k, np.zeros(num_outputs)) + _binary(g.target[i])
            counts[k] += 1
    return {k: v / counts[k] for k, v in sums.items()}, {k: v / counts[k] for k, v in hits.items()}


def _fill(out: np.ndarray, enc: EncodedGraph, keys: list, table: dict) -> np.ndarray:
    """`out` with each category row whose key is in `table` replaced by its entry."""
    for i, k in enumerate(keys):
        if enc.category[i] >= 0 and k in table:
            out[i] = table[k]
    return out


def column_categories(taxonomy: Taxonomy) -> np.ndarray:
    """int64 [A]: the category index of each output column."""
    sizes = [s.stop - s.start for s in taxonomy.output_slices.values()]
    return np.repeat(np.arange(len(sizes), dtype=np.int64), sizes)


def _category_rates(enc: EncodedGraph, taxonomy: Taxonomy, rates: np.ndarray) -> np.ndarray:
    """float64 [N, A]: each category row gets its category's slice of `rates` [A]."""
    own = enc.category[:, None] == column_categories(taxonomy)[None, :]  # [N, A]
    return np.where(own, rates[None, :].astype(np.float64), 0.0)


class ClassPrior:
    """The mean ground-truth vector, and the affordance frequencies, of each input label over
    the training nodes."""

    def __init__(
        self,
        taxonomy: Taxonomy,
        means: dict[int, np.ndarray],
        rates: dict[int, np.ndarray] | None = None,
        base: np.ndarray | None = None,
    ):
        self.taxonomy = taxonomy
        self.means = means  # label index → float64 [A]: mean distribution
        self.rates = rates or {}  # label index → float64 [A]: P(affords a | class)
        self.base = base if base is not None else np.zeros(taxonomy.num_outputs)  # [A]: overall

    @classmethod
    def fit(cls, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy) -> ClassPrior:
        means, rates = _group_rates(graphs, taxonomy.num_outputs, lambda g: g.labels.tolist())
        total_hits = np.zeros(taxonomy.num_outputs)  # [A]
        per_column = np.zeros(taxonomy.num_outputs)  # [A]: labelled nodes of the column's category
        for g in graphs:
            assert g.target is not None
            rows = _labelled(g)
            total_hits += _binary(g.target[rows]).sum(axis=0)
            per_column += _category_rates(g, taxonomy, np.ones(taxonomy.num_outputs))[rows].sum(0)
        base = np.divide(
            total_hits, per_column, out=np.zeros_like(total_hits), where=per_column > 0
        )
        return cls(taxonomy, means, rates, base)

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        out = uniform_rows(enc, self.taxonomy)  # fallback for classes never labelled in training
        return _fill(out, enc, enc.labels.tolist(), self.means)

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: P(affords a | class); the overall rate for unseen classes."""
        out = _category_rates(enc, self.taxonomy, self.base)
        return _fill(out, enc, enc.labels.tolist(), self.rates)


def _fit_linear(
    x: np.ndarray,
    y: np.ndarray,
    data_loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    l2: float,
    steps: int,
    gen: torch.Generator,
) -> np.ndarray:
    """Weights float64 [F, K] on x [M, F] (last column 1, unpenalized) minimizing
    data_loss(x @ w, y) + l2·Σ w[:-1]², by LBFGS from a seeded start."""
    xt = torch.as_tensor(x, dtype=torch.float64)  # [M, F]
    yt = torch.as_tensor(y, dtype=torch.float64)  # [M, K]
    w = 0.01 * torch.randn(x.shape[1], y.shape[1], generator=gen, dtype=torch.float64)
    w.requires_grad_(True)
    opt = torch.optim.LBFGS([w], lr=1.0, max_iter=steps, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = data_loss(xt @ w, yt) + l2 * (w[:-1] ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    return w.detach().numpy().copy()


def fit_logistic(
    x: np.ndarray,
    y: np.ndarray,
    l2: float = 1e-3,
    steps: int = 300,
    seed: int = 0,
    masked: bool = False,
) -> np.ndarray:
    """Independent logistic regressions, one per column of y [M, K] in {0, 1} (with `masked`,
    NaN entries are unknown and left out), on x [M, F] (last column the constant 1, not
    penalized): weights float64 [F, K] (BCE + L2, LBFGS)."""
    bce = torch.nn.BCEWithLogitsLoss(reduction="sum")
    gen = torch.Generator().manual_seed(seed)

    def loss(z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        if masked:
            known = ~torch.isnan(t)
            return bce(z[known], t[known]) / z.shape[0]
        return bce(z, t) / z.shape[0]

    return _fit_linear(x, y, loss, l2, steps, gen)


def _soft_cross_entropy(z: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy of softmax(z) [M, k] against soft targets t [M, k]."""
    return -(t * torch.log_softmax(z, dim=1)).sum(1).mean()


class RoomContext:
    """Per-category softmax regression on log(1 + room class counts)."""

    def __init__(
        self,
        taxonomy: Taxonomy,
        models: dict[int, np.ndarray],
        logistic: dict[int, np.ndarray] | None = None,
    ):
        self.taxonomy = taxonomy
        self.models = models  # category index → float64 [classes + 1, k] softmax weights
        self.logistic = logistic or {}  # category index → float64 [classes + 1, k] weights

    @staticmethod
    def features(enc: EncodedGraph, num_classes: int) -> np.ndarray:
        """float64 [N, num_classes + 1]: log1p room counts and a constant 1."""
        counts = np.log1p(room_class_counts(enc, num_classes))  # [N, classes]
        return np.hstack([counts, np.ones((enc.num_nodes, 1))])

    @classmethod
    def fit(
        cls,
        graphs: Sequence[EncodedGraph],
        taxonomy: Taxonomy,
        l2: float = 1e-3,
        steps: int = 300,
        seed: int = 0,
    ) -> RoomContext:
        num_classes = len(taxonomy.classes)
        slices = list(taxonomy.output_slices.values())
        feats: dict[int, list[np.ndarray]] = defaultdict(list)
        targets: dict[int, list[np.ndarray]] = defaultdict(list)
        for g in graphs:
            assert g.target is not None
            rows = _labelled(g)
            if rows.size == 0:
                continue
            f = cls.features(g, num_classes)[rows]  # [M, classes + 1]
            for c in np.unique(g.category[rows]).tolist():
                sel = g.category[rows] == c
                feats[c].append(f[sel])
                targets[c].append(g.target[rows[sel]][:, slices[c]])
        gen = torch.Generator().manual_seed(seed)  # one stream over the categories
        models = {
            c: _fit_linear(
                np.vstack(feats[c]), np.vstack(targets[c]), _soft_cross_entropy, l2, steps, gen
            )
            for c in feats
        }
        logistic = {
            c: fit_logistic(np.vstack(feats[c]), _binary(np.vstack(targets[c])), l2, steps, seed)
            for c in feats
        }
        return cls(taxonomy, models, logistic)

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        out = uniform_rows(enc, self.taxonomy)
        slices = list(self.taxonomy.output_slices.values())
        f = self.features(enc, len(self.taxonomy.classes))  # [N, classes + 1]
        for c, w in self.models.items():
            rows = np.flatnonzero(enc.category == c)
            if rows.size:
                out[rows, slices[c]] = softmax(f[rows] @ w, axis=1)  # [R, k]
        return out

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: the per-affordance logistic regressions."""
        out = np.zeros((enc.num_nodes, self.taxonomy.num_outputs))
        slices = list(self.taxonomy.output_slices.values())
        f = self.features(enc, len(self.taxonomy.classes))  # [N, classes + 1]
        for c, w in self.logistic.items():
            rows = np.flatnonzero(enc.category == c)
            if rows.size:
                out[rows, slices[c]] = expit(f[rows] @ w)  # [R, k]
        return out


class RoomTypeReference:
    """Mean ground truth per (label, room-type vote); the class prior where a pair is unseen."""

    def __init__(
        self,
        prior: ClassPrior,
        means: dict[tuple[int, str], np.ndarray],
        rates: dict[tuple[int, str], np.ndarray] | None = None,
    ):
        self.prior = prior
        self.means = means  # (label index, room type) → float64 [A]
        self.rates = rates or {}  # (label index, room type) → float64 [A]: P(affords a)

    @staticmethod
    def _keys(enc: EncodedGraph) -> list[tuple[int, str]]:
        return list(zip(enc.labels.tolist(), room_types_of(enc), strict=True))

    @classmethod
    def fit(cls, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy) -> RoomTypeReference:
        means, rates = _group_rates(graphs, taxonomy.num_outputs, cls._keys)
        return cls(
            ClassPrior.fit(graphs, taxonomy),
            {k: m for k, m in means.items() if k[1]},
            {k: r for k, r in rates.items() if k[1]},
        )

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        return _fill(self.prior.predict_graph(enc), enc, self._keys(enc), self.means)

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: P(affords a | class, room type); the class prior where unseen."""
        return _fill(self.prior.success_graph(enc), enc, self._keys(enc), self.rates)
