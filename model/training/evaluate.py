"""Evaluation on held-out graphs: the paper's Table I (distances) and Table II (correlations).

Table I compares each labelled node's predicted distribution with its ground truth, in two
readings of scipy's 1-D distances:
- (a) `indexed`: support = affordance index 0..k-1, weights = the probabilities;
- (b) `samples`: the two probability vectors themselves treated as k samples each
  (probably what the paper computed).
Table II correlates (Pearson) each predicted affordance, and each ground-truth affordance, with
the presence (0/1) of each class in the node's room, over the labelled nodes of a category, and
gives the Frobenius norm of the difference. An undefined correlation (a constant column, e.g. a
class present in every or no room, or a constant prediction) counts as 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from model.data.encoding import EncodedGraph
from model.taxonomy.taxonomy import Taxonomy
from model.training.baselines import Estimator, room_class_counts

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


def collect(estimator: Estimator, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy) -> NodeSet:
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


def distances(pred: np.ndarray, truth: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """Per-node Wasserstein and energy distances [M] in both readings."""
    k = pred.shape[1]
    support = np.arange(k, dtype=np.float64)
    out: dict[str, dict[str, np.ndarray]] = {r: {} for r in READINGS}
    for name, fn in (
        ("wasserstein", stats.wasserstein_distance),
        ("energy", stats.energy_distance),
    ):
        out["indexed"][name] = np.array(
            [fn(support, support, p, t) for p, t in zip(pred, truth, strict=True)]
        )
        out["samples"][name] = np.array([fn(p, t) for p, t in zip(pred, truth, strict=True)])
    return out


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def moments(values: np.ndarray) -> dict[str, float | None]:
    """Mean, variance (ddof=1), skewness and excess kurtosis (Fisher), as in Table I."""
    if values.size == 0:
        return {"mean": None, "variance": None, "skewness": None, "kurtosis": None}
    with np.errstate(all="ignore"):
        return {
            "mean": _finite(float(np.mean(values))),
            "variance": _finite(float(np.var(values, ddof=1))) if values.size > 1 else None,
            "skewness": _finite(float(stats.skew(values))),
            "kurtosis": _finite(float(stats.kurtosis(values))),
        }


def pearson_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[k, C] Pearson correlations of each column of a [M, k] with each column of b [M, C].

    Entries with a constant column are NaN.
    """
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
    estimator: Estimator, graphs: Sequence[EncodedGraph], taxonomy: Taxonomy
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
                float(((nodes.pred[sel] - nodes.truth[sel]) ** 2).sum(axis=1).mean())
                if sel.any()
                else None
            ),
            **{
                f"{m}_{r}_mean": _finite(float(dist[r][m][sel].mean())) if sel.any() else None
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
    """The issue's targets on mean Wasserstein (a) averaged over the categories."""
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
    """Adapts a Predictor (anything with `forward_probs`) to the Estimator protocol."""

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

    def __init__(self, inner: Estimator, taxonomy: Taxonomy):
        self.inner = inner
        self.taxonomy = taxonomy

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        p = self.inner.predict_graph(enc)  # [N, A]
        out = np.zeros_like(p)
        for c, s in enumerate(self.taxonomy.output_slices.values()):
            rows = np.flatnonzero(enc.category == c)
            out[rows, s.start + p[rows, s].argmax(axis=1)] = 1.0
        return out


ESTIMATOR_NAMES = {
    "ceci": "CECI (evaluated checkpoint)",
    "previous": "previous shipped model (v1)",
    "class_prior": "class prior",
    "room_context": "room context (softmax regression)",
    "room_type": "room-type reference",
}
OBJECT_NAMES = {
    "ceci": "CECI (evaluated checkpoint)",
    "ceci_no_room_types": "CECI, room types withheld",
    "previous": "previous shipped model (v1)",
    "class_prior": "class prior",
    "room_context": "room context (logistic regression)",
    "room_type": "room-type reference",
}
ROOM_NAMES = {
    "ceci": "CECI room-level expectation",
    "ceci_no_room_types": "CECI room-level expectation, room types withheld",
    "ceci_independence": "CECI success, independence product",
    "previous": "previous model (v1), independence product",
    "class_prior": "class prior, independence product",
    "room_context": "room context (logistic regression)",
    "room_type": "room-type base rate",
    "base_rate": "constant base rate",
    "observed_base_rate": "base rate given an observed candidate",
}
_UNTYPED = ("ceci_no_room_types",)  # rows only when the test graphs carry room types
GAMING_NAMES = {
    "constant_first": "constant [1, 0, 0] for every node",
    "ceci_argmax": "CECI argmax as a one-hot vector",
    "previous_argmax": "previous model argmax as a one-hot vector",
}


LAST_NAME = "last shipped model (version {})"


def _names(names: dict[str, str], typed: bool, last: dict[str, str]) -> dict[str, str]:
    """Row names in table order: the untyped rows only with room types, `last` after them."""
    out = {k: v for k, v in names.items() if (typed or k not in _UNTYPED) and k != "previous"}
    keys = list(out)
    at = max((keys.index(k) + 1 for k in (*_UNTYPED, "ceci_independence") if k in out), default=1)
    ordered = {k: out[k] for k in keys[:at]} | last | {"previous": names["previous"]}
    return ordered | {k: out[k] for k in keys[at:]}


def _checkpoint(info: Any) -> dict[str, str]:
    return {"name": info.name, "version": info.version, "sha256": info.sha256}


def evaluate_all(
    predictor: Any,
    train_graphs: Sequence[EncodedGraph],
    test_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    previous: Any | None = None,
    *,
    last: Any | None = None,
    draws: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """Fit the baselines on `train_graphs`; evaluate them, the predictor and the `previous`
    predictor (default: the predictor itself) on `test_graphs`: proper scores of the success
    probabilities (objects and rooms, with scene-bootstrap intervals of the differences to
    the predictor; `model.training.proper_eval`) and Tables I/II of the distributions. `last`
    (optional): the last shipped v2 predictor, scored beside them on the proper scores."""
    from model.training.baselines import ClassPrior, RoomContext, RoomTypeReference
    from model.training.estimators import (
        DistributionSuccess,
        IndependenceRooms,
        WithoutRoomTypes,
        checkpoint_estimator,
        full_graphs,
        has_room_types,
    )
    from model.training.proper_eval import proper_scores
    from model.training.room_baselines import (
        BaseRate,
        ObservedBaseRate,
        RoomContextRooms,
        RoomTypeRate,
    )

    prev = previous if previous is not None else predictor
    class_prior = ClassPrior.fit(train_graphs, taxonomy)
    room_context = RoomContext.fit(train_graphs, taxonomy)
    room_type = RoomTypeReference.fit(train_graphs, taxonomy)
    distributions: dict[str, Estimator] = {
        "ceci": PredictorEstimator(predictor),
        "previous": PredictorEstimator(prev),
        "class_prior": class_prior,
        "room_context": room_context,
        "room_type": room_type,
    }
    results = {k: evaluate_estimator(e, test_graphs, taxonomy) for k, e in distributions.items()}
    gaming_estimators: dict[str, Estimator] = {
        "constant_first": ConstantFirst(taxonomy),
        "ceci_argmax": ArgmaxOneHot(distributions["ceci"], taxonomy),
        "previous_argmax": ArgmaxOneHot(distributions["previous"], taxonomy),
    }
    gaming = {}
    for k, e in gaming_estimators.items():
        r = evaluate_estimator(e, test_graphs, taxonomy)
        gaming[k] = {
            "table_i": r["table_i"],
            "per_category": r["per_category"],
            "wasserstein_indexed_category_mean": r["wasserstein_indexed_category_mean"],
        }

    model = checkpoint_estimator(predictor)
    previous_model = DistributionSuccess(prev)
    full_train = full_graphs(train_graphs)
    # Both settings when the test graphs give the model room types as input.
    typed = has_room_types(test_graphs)
    untyped = {"ceci_no_room_types": WithoutRoomTypes(model)} if typed else {}
    last_rows = {"last": checkpoint_estimator(last)} if last is not None else {}
    proper = proper_scores(
        {
            "ceci": model,
            **untyped,
            **last_rows,
            "previous": previous_model,
            "class_prior": class_prior,
            "room_context": room_context,
            "room_type": room_type,
        },
        {
            "ceci": model,
            **untyped,
            "ceci_independence": IndependenceRooms(model),
            **last_rows,
            "previous": previous_model,
            "class_prior": IndependenceRooms(class_prior),
            "room_context": RoomContextRooms.fit(full_train, taxonomy, seed=seed),
            "room_type": RoomTypeRate.fit(full_train, taxonomy),
            "base_rate": BaseRate.fit(full_train, taxonomy),
            "observed_base_rate": ObservedBaseRate.fit(full_train, taxonomy, seed=seed),
        },
        test_graphs,
        taxonomy,
        draws=draws,
        seed=seed,
    )
    last_name = {"last": LAST_NAME.format(last.info.version)} if last is not None else {}
    return {
        "checkpoint": _checkpoint(predictor.info),
        "previous_checkpoint": _checkpoint(prev.info),
        "last_checkpoint": _checkpoint(last.info) if last is not None else None,
        "estimator": type(model).__name__,
        "room_types_input": typed,
        "test_graphs": len(test_graphs),
        "estimator_names": dict(ESTIMATOR_NAMES),
        "object_names": _names(OBJECT_NAMES, typed, last_name),
        "room_names": _names(ROOM_NAMES, typed, last_name),
        "gaming_names": dict(GAMING_NAMES),
        "proper_scores": proper,
        "goals": proper_goals(proper),
        "readings": dict(READINGS),
        "results": results,
        "gaming": gaming,
        "targets": targets(results),
        "paper": {
            "note": "published figures; a different dataset build",
            "table_i": PAPER_TABLE_I,
            "table_ii_frobenius": PAPER_TABLE_II,
        },
    }


def proper_goals(proper: Mapping[str, Any]) -> dict[str, Any]:
    """Issue 12's goals on the proper scores, each with the figures it was judged on."""
    obj = proper["objects"]["scores"]
    floor = proper["objects"]["ece_if_calibrated"]
    cats = [c for c in obj["ceci"] if c != "mean"]
    goals: dict[str, Any] = {
        "object_brier": {
            "rule": "mean object Brier <= 0.85 x the previous model's",
            "ceci": obj["ceci"]["mean"]["brier"],
            "reference": obj["previous"]["mean"]["brier"],
            "met": obj["ceci"]["mean"]["brier"] <= 0.85 * obj["previous"]["mean"]["brier"],
        },
        "object_ece": {
            "rule": "object ECE <= 0.03 in every category (reference: the median ECE of a "
            "perfectly calibrated predictor with the same p, from sampling alone)",
            "ceci": {c: obj["ceci"][c]["ece"] for c in cats},
            "reference": {c: floor[c]["median"] for c in cats},
            "met": all(obj["ceci"][c]["ece"] <= 0.03 for c in cats),
        },
        "object_vs_room_type": {
            "rule": "object Brier no worse than the room-type reference in any category",
            "ceci": {c: obj["ceci"][c]["brier"] for c in cats},
            "reference": {c: obj["room_type"][c]["brier"] for c in cats},
            "met": all(obj["ceci"][c]["brier"] <= obj["room_type"][c]["brier"] for c in cats),
        },
    }
    room_brier, room_base = {}, {}
    for level, entry in proper["rooms"].items():
        sc = entry["all"]["scores"]
        room_brier[level] = {
            "ceci": sc["ceci"]["mean"]["brier"],
            "reference": sc["previous"]["mean"]["brier"],
            "met": sc["ceci"]["mean"]["brier"] <= 0.8 * sc["previous"]["mean"]["brier"],
        }
        room_base[level] = {
            "ceci": {c: sc["ceci"][c]["brier"] for c in cats},
            "reference": {c: sc["base_rate"][c]["brier"] for c in cats},
            "met": all(sc["ceci"][c]["brier"] < sc["base_rate"][c]["brier"] for c in cats),
        }
    goals["room_brier"] = {
        "rule": "mean room Brier <= 0.8 x the independence product of the previous model, "
        "at every deletion level",
        "levels": room_brier,
        "met": all(v["met"] for v in room_brier.values()),
    }
    goals["room_vs_constant"] = {
        "rule": "room Brier below the constant base rate in every category, at every level",
        "levels": room_base,
        "met": all(v["met"] for v in room_base.values()),
    }
    return goals


def write_report(report: Mapping[str, Any], taxonomy: Taxonomy, out_dir: str | Path) -> list[Path]:
    """Write report.json, report.md and the figures into `out_dir` (`model.training.report`)."""
    from model.training.report import write_report as write

    return write(report, taxonomy, out_dir)
