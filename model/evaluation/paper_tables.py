"""The paper's Table I (distances) and Table II (correlations) on held-out graphs, and the
estimators that show how the tables can be gamed."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy import stats

from model.data.encoding import EncodedGraph
from model.evaluation.object_baselines import room_class_counts
from model.evaluation.report_format import finite
from model.evaluation.scores import brier_rows
from model.taxonomy.taxonomy import Taxonomy


class DistributionEstimator(Protocol):
    """Anything that turns an encoded graph into per-category distributions [N, A]."""

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray: ...


READINGS = {
    "indexed": "(a) support = affordance index, weights = probabilities",
    "samples": "(b) probability vectors treated as samples",
}

# The paper's published figures (a different dataset build: their own HM3D mapping and split).
PAPER_TABLE_I = {
    "wasserstein": {"mean": 0.1517, "variance": 0.01371, "skewness": 0.5635, "kurtosis": -0.9086},
    "energy": {"mean": 0.3205, "variance": 0.02245, "skewness": 0.0491, "kurtosis": -0.8878},
}
PAPER_TABLE_II = {
    "chair": 0.0605,
    "fabric": 0.0606,
    "container_solids": 0.2062,
    "container_liquids": 0.1697,
}


@dataclass(slots=True)
class NodeSet:
    """The labelled nodes of a split, one row each, for one estimator."""

    pred: np.ndarray  # float64 [M, k]: predicted distribution over the node's category slice
    truth: np.ndarray  # float64 [M, k]: ground truth over the same slice
    category: np.ndarray  # int64 [M]
    presence: np.ndarray  # float64 [M, num_classes]: 1 where the class is in the node's room


def collect(
    estimator: DistributionEstimator, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy
) -> NodeSet:
    """Run an estimator on every graph and keep the labelled nodes' slices."""
    slices = list(taxonomy.output_slices.values())
    widths = {s.stop - s.start for s in slices}
    if len(widths) != 1:
        raise ValueError(f"evaluation needs equal-sized categories, got sizes {sorted(widths)}")
    k = widths.pop()
    preds, truths, cats, pres = [], [], [], []
    for g in graphs:
        if g.target is None or g.has_target is None:
            raise ValueError(f"graph {g.scene_id!r} has no targets (encode with_targets)")
        rows = np.flatnonzero(g.has_target & (g.category >= 0))
        if rows.size == 0:
            continue
        probs = estimator.predict_graph(g)  # [N, A]
        presence = (room_class_counts(g, len(taxonomy.classes)) > 0).astype(np.float64)
        for i in rows.tolist():
            s = slices[int(g.category[i])]
            preds.append(probs[i, s])
            truths.append(g.target[i, s].astype(np.float64))
        cats.append(g.category[rows])
        pres.append(presence[rows])
    if not preds:
        raise ValueError("no labelled nodes to evaluate")
    return NodeSet(
        pred=np.asarray(preds).reshape(-1, k),
        truth=np.asarray(truths).reshape(-1, k),
        category=np.concatenate(cats),
        presence=np.vstack(pres),
    )


def wasserstein_indexed(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """float64 [M]: W(a) per row of pred, truth [M, k], the Wasserstein distance with support
    the affordance index 0..k-1 and the probabilities as weights (reading (a))."""
    support = np.arange(pred.shape[1], dtype=np.float64)
    return np.array(
        [
            stats.wasserstein_distance(support, support, p, t)
            for p, t in zip(pred, truth, strict=True)
        ]
    )


def distances(pred: np.ndarray, truth: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Per-node Wasserstein and energy distances [M] in both readings."""
    support = np.arange(pred.shape[1], dtype=np.float64)
    pairs = list(zip(pred, truth, strict=True))
    return {
        "indexed": {
            "wasserstein": wasserstein_indexed(pred, truth),
            "energy": np.array([stats.energy_distance(support, support, p, t) for p, t in pairs]),
        },
        "samples": {
            "wasserstein": np.array([stats.wasserstein_distance(p, t) for p, t in pairs]),
            "energy": np.array([stats.energy_distance(p, t) for p, t in pairs]),
        },
    }


def moments(values: np.ndarray) -> dict[str, float | None]:
    """Mean, variance (ddof=1), skewness and excess kurtosis (Fisher), as in Table I."""
    if values.size == 0:
        return {"mean": None, "variance": None, "skewness": None, "kurtosis": None}
    with np.errstate(all="ignore"):
        return {
            "mean": finite(float(np.mean(values))),
            "variance": finite(float(np.var(values, ddof=1))) if values.size > 1 else None,
            "skewness": finite(float(stats.skew(values))),
            "kurtosis": finite(float(stats.kurtosis(values))),
        }


def pearson_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[k, C] Pearson correlations of each column of a [M, k] with each column of b [M, C]."""
    ac = a - a.mean(axis=0)
    bc = b - b.mean(axis=0)
    num = ac.T @ bc  # [k, C]
    den = np.sqrt((ac**2).sum(axis=0))[:, None] * np.sqrt((bc**2).sum(axis=0))[None, :]
    with np.errstate(all="ignore"):
        r = num / den
    r[~(den > 1e-12)] = np.nan
    return r


def correlation_table(nodes: NodeSet, taxonomy: Taxonomy) -> dict[str, dict[str, Any]]:
    """Table II per category: predicted and GT correlation matrices and their Frobenius gap."""
    out: dict[str, dict[str, Any]] = {}
    for c, name in enumerate(taxonomy.categories):
        sel = nodes.category == c
        if sel.sum() < 2:
            out[name] = {"nodes": int(sel.sum()), "frobenius": None}
            continue
        pred_r = pearson_matrix(nodes.pred[sel], nodes.presence[sel])  # [k, C]
        true_r = pearson_matrix(nodes.truth[sel], nodes.presence[sel])  # [k, C]
        diff = np.nan_to_num(pred_r) - np.nan_to_num(true_r)
        out[name] = {
            "nodes": int(sel.sum()),
            "frobenius": float(np.linalg.norm(diff)),
            "pred_corr": pred_r,
            "true_corr": true_r,
        }
    return out


def evaluate_estimator(
    estimator: DistributionEstimator, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy
) -> dict[str, Any]:
    """Table I (pooled and per category) and Table II for one estimator."""
    nodes = collect(estimator, graphs, taxonomy)
    dist = distances(nodes.pred, nodes.truth)
    table_i = {r: {m: moments(v) for m, v in d.items()} for r, d in dist.items()}
    per_cat: dict[str, Any] = {}
    for c, name in enumerate(taxonomy.categories):
        sel = nodes.category == c
        per_cat[name] = {
            "nodes": int(sel.sum()),
            "brier_distribution": (
                float(brier_rows(nodes.pred[sel], nodes.truth[sel]).mean()) if sel.any() else None
            ),
            **{
                f"{m}_{r}_mean": finite(float(dist[r][m][sel].mean())) if sel.any() else None
                for r in READINGS
                for m in ("wasserstein", "energy")
            },
        }
    cat_means = [v["wasserstein_indexed_mean"] for v in per_cat.values()]
    defined = [v for v in cat_means if v is not None]
    return {
        "nodes": int(nodes.category.size),
        "table_i": table_i,
        "per_category": per_cat,
        "wasserstein_indexed_category_mean": float(np.mean(defined)) if defined else None,
        "table_ii": correlation_table(nodes, taxonomy),
    }


def targets(results: Mapping[str, Mapping[str, Any]], model: str = "ceci") -> dict[str, Any]:
    """The targets on mean W(a) averaged over the categories: CECI against the class prior, the
    room context and the room-type reference."""
    w = {name: r["wasserstein_indexed_category_mean"] for name, r in results.items()}
    ceci = w[model]
    rules = {
        "beats_class_prior": ("class_prior", 0.75, "CECI <= 0.75 x class prior"),
        "no_worse_than_room_context": ("room_context", 1.0, "CECI <= room context"),
        "near_room_type_reference": ("room_type", 1.10, "CECI <= 1.10 x room-type reference"),
    }
    checks: dict[str, Any] = {}
    for key, (ref_name, factor, rule) in rules.items():
        ref = w[ref_name]
        checks[key] = {
            "rule": rule,
            "ceci": ceci,
            "reference": ref,
            "ratio": ceci / ref if ref else None,
            "met": ceci <= factor * ref + 1e-12,
        }
    return checks


class PredictorEstimator:
    """Adapts a Predictor (anything with `forward_probs`) to `DistributionEstimator`."""

    def __init__(self, predictor: Any):
        self.predictor = predictor

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.predictor.forward_probs(enc), dtype=np.float64)


class ConstantFirst:
    """Puts all mass on each category's first affordance, for every node: a gaming check."""

    def __init__(self, taxonomy: Taxonomy):
        self.taxonomy = taxonomy

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        out = np.zeros((enc.num_nodes, self.taxonomy.num_outputs))
        for c, s in enumerate(self.taxonomy.output_slices.values()):
            out[enc.category == c, s.start] = 1.0
        return out


class ArgmaxOneHot:
    """An estimator's most probable affordance as a one-hot vector: a gaming check."""

    def __init__(self, inner: DistributionEstimator, taxonomy: Taxonomy):
        self.inner = inner
        self.taxonomy = taxonomy

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        p = self.inner.predict_graph(enc)  # [N, A]
        out = np.zeros_like(p)
        for c, s in enumerate(self.taxonomy.output_slices.values()):
            rows = np.flatnonzero(enc.category == c)
            out[rows, s.start + p[rows, s].argmax(axis=1)] = 1.0
        return out
