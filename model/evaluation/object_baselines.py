"""Object-level reference estimators, fitted on training graphs only: `ClassPrior`,
`RoomContext` (regressions on log(1 + count) of the classes in the node's room) and
`RoomTypeReference` (per class and room type). Each gives float64 [N, A] distributions
(`predict_graph`) and success probabilities (`success_graph`)."""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np
import torch
from scipy.special import expit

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


def _category_rates(enc: EncodedGraph, taxonomy: Taxonomy, rates: np.ndarray) -> np.ndarray:
    """float64 [N, A]: each category row gets its category's slice of `rates` [A]."""
    mask = np.zeros((enc.num_nodes, taxonomy.num_outputs))
    for c, s in enumerate(taxonomy.output_slices.values()):
        mask[enc.category == c, s] = 1.0
    return mask * rates[None, :]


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
        sums: dict[int, np.ndarray] = {}
        hits: dict[int, np.ndarray] = {}
        counts: dict[int, int] = defaultdict(int)
        slices = list(taxonomy.output_slices.values())
        total_hits = np.zeros(taxonomy.num_outputs)  # [A]
        per_column = np.zeros(taxonomy.num_outputs)  # [A]: labelled nodes of the column's category
        for g in graphs:
            assert g.target is not None
            for i in _labelled(g).tolist():
                lab = int(g.labels[i])
                sums[lab] = sums.get(lab, np.zeros(taxonomy.num_outputs)) + g.target[i]
                hits[lab] = hits.get(lab, np.zeros(taxonomy.num_outputs)) + _binary(g.target[i])
                counts[lab] += 1
                total_hits += _binary(g.target[i])
                per_column[slices[int(g.category[i])]] += 1
        base = np.divide(
            total_hits, per_column, out=np.zeros_like(total_hits), where=per_column > 0
        )
        return cls(
            taxonomy,
            {lab: s / counts[lab] for lab, s in sums.items()},
            {lab: h / counts[lab] for lab, h in hits.items()},
            base,
        )

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        out = uniform_rows(enc, self.taxonomy)  # fallback for classes never labelled in training
        for i, lab in enumerate(enc.labels.tolist()):
            if enc.category[i] >= 0 and lab in self.means:
                out[i] = self.means[lab]
        return out

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: P(affords a | class); the overall rate for unseen classes."""
        out = _category_rates(enc, self.taxonomy, self.base)
        for i, lab in enumerate(enc.labels.tolist()):
            if enc.category[i] >= 0 and lab in self.rates:
                out[i] = self.rates[lab]
        return out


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
    x: np.ndarray, y: np.ndarray, l2: float = 1e-3, steps: int = 300, seed: int = 0
) -> np.ndarray:
    """Independent logistic regressions, one per column of y [M, K] in {0, 1}, on x [M, F]
    (last column the constant 1, not penalized): weights float64 [F, K] (BCE + L2, LBFGS)."""
    bce = torch.nn.BCEWithLogitsLoss(reduction="sum")
    gen = torch.Generator().manual_seed(seed)
    return _fit_linear(x, y, lambda z, t: bce(z, t) / z.shape[0], l2, steps, gen)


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
                z = f[rows] @ w  # [R, k]
                z -= z.max(axis=1, keepdims=True)
                p = np.exp(z)
                out[rows, slices[c]] = p / p.sum(axis=1, keepdims=True)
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
        min_count: int = 1,
        rates: dict[tuple[int, str], np.ndarray] | None = None,
    ):
        self.prior = prior
        self.means = means  # (label index, room type) → float64 [A]
        self.min_count = min_count
        self.rates = rates or {}  # (label index, room type) → float64 [A]: P(affords a)

    @classmethod
    def fit(cls, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy) -> RoomTypeReference:
        sums: dict[tuple[int, str], np.ndarray] = {}
        hits: dict[tuple[int, str], np.ndarray] = {}
        counts: dict[tuple[int, str], int] = defaultdict(int)
        for g in graphs:
            assert g.target is not None
            types = room_types_of(g)
            for i in _labelled(g).tolist():
                key = (int(g.labels[i]), types[i])
                sums[key] = sums.get(key, np.zeros(taxonomy.num_outputs)) + g.target[i]
                hits[key] = hits.get(key, np.zeros(taxonomy.num_outputs)) + _binary(g.target[i])
                counts[key] += 1
        means = {k: s / counts[k] for k, s in sums.items() if k[1]}
        rates = {k: h / counts[k] for k, h in hits.items() if k[1]}
        return cls(ClassPrior.fit(graphs, taxonomy), means, rates=rates)

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        out = self.prior.predict_graph(enc)
        types = room_types_of(enc)
        for i, lab in enumerate(enc.labels.tolist()):
            key = (lab, types[i])
            if enc.category[i] >= 0 and key in self.means:
                out[i] = self.means[key]
        return out

    def success_graph(self, enc: EncodedGraph) -> np.ndarray:
        """float64 [N, A]: P(affords a | class, room type); the class prior where unseen."""
        out = self.prior.success_graph(enc)
        types = room_types_of(enc)
        for i, lab in enumerate(enc.labels.tolist()):
            key = (lab, types[i])
            if enc.category[i] >= 0 and key in self.rates:
                out[i] = self.rates[key]
        return out
