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

import json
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


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return [_jsonable(v) for v in x.tolist()]
    if isinstance(x, float | np.floating):
        return _finite(float(x))
    if isinstance(x, np.integer | np.bool_):
        return x.item()
    return x


def report_json(report: Mapping[str, Any]) -> str:
    """The report as JSON (NaN → null)."""
    return json.dumps(_jsonable(dict(report)), indent=2, sort_keys=False) + "\n"


def save_heatmaps(
    table_ii: Mapping[str, Mapping[str, Any]], taxonomy: Taxonomy, out_dir: Path, prefix: str
) -> list[Path]:
    """The paper's Fig. 2: per category, predicted (top) and GT (bottom) correlation heatmaps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for name, entry in table_ii.items():
        if entry.get("frobenius") is None:
            continue
        affs = taxonomy.categories[name].affordances
        fig, axes = plt.subplots(2, 1, figsize=(12, 3.4), sharex=True, constrained_layout=True)
        im = None
        for ax, key, title in (
            (axes[0], "pred_corr", "predicted"),
            (axes[1], "true_corr", "ground truth"),
        ):
            m = np.nan_to_num(np.asarray(entry[key], dtype=np.float64))
            im = ax.imshow(m, cmap="coolwarm", vmin=-1, vmax=1, aspect="auto")
            ax.set_yticks(range(len(affs)), affs, fontsize=7)
            ax.set_title(f"{name}: {title}", fontsize=8)
        axes[1].set_xticks(range(len(taxonomy.classes)), taxonomy.classes, rotation=90, fontsize=6)
        assert im is not None
        fig.colorbar(im, ax=axes, shrink=0.8, label="Pearson r")
        p = out_dir / f"{prefix}_{name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int):
        return str(x)
    return f"{x:.{digits}f}"


def _sweep_runs(doc: Mapping[str, Any], stage: str = "") -> list[tuple[str, Mapping[str, Any]]]:
    runs = [(stage, r) for r in doc.get("runs", []) if isinstance(r, Mapping)]
    for key, value in doc.items():
        if isinstance(value, Mapping) and key != "chosen":
            runs += _sweep_runs(value, key)
    return runs


def sweep_table(doc: Mapping[str, Any]) -> list[str]:
    """Markdown rows for every run in a sweep document (runs may sit in named stages)."""
    lines = [
        "| stage | hidden | dropout | val loss | best epoch | epochs run |",
        "|---|---|---|---|---|---|",
    ]
    for stage, r in _sweep_runs(doc):
        lines.append(
            f"| {stage or '-'} | {r.get('hidden')} | {r.get('dropout')} | "
            f"{_fmt(r.get('val_loss'), 5)} | {r.get('best_epoch')} | {r.get('epochs_run')} |"
        )
    if isinstance(doc.get("chosen"), Mapping):
        lines += ["", f"Chosen: {dict(doc['chosen'])}."]
    return lines


def report_markdown(report: Mapping[str, Any], taxonomy: Taxonomy) -> str:
    """A human-readable report: Tables I and II for every estimator, targets and paper figures."""
    res = report["results"]
    names = report["estimator_names"]
    lines = [
        "# CECI evaluation report",
        "",
        f"Checkpoint: `{report['checkpoint']['name']}` version {report['checkpoint']['version']}"
        f" (sha256 `{report['checkpoint']['sha256'][:16]}…`).",
        f"Evaluated on {report['test_graphs']} held-out test graphs; {res['ceci']['nodes']}"
        " labelled nodes. Baselines are fitted on the training graphs only.",
        "",
    ]
    for note in report.get("notes", []):
        lines.append(f"- {note}")
    lines += ["", "## Table I: statistical distance (pooled over all labelled nodes)", ""]
    for r, desc in READINGS.items():
        lines += [
            f"### Reading {desc}",
            "",
            "| estimator | metric | mean | variance | skewness | kurtosis |",
            "|---|---|---|---|---|---|",
        ]
        for key, label in names.items():
            for m in ("wasserstein", "energy"):
                s = res[key]["table_i"][r][m]
                lines.append(
                    f"| {label} | {m} | {_fmt(s['mean'])} | {_fmt(s['variance'], 5)} | "
                    f"{_fmt(s['skewness'])} | {_fmt(s['kurtosis'])} |"
                )
        lines.append("")
    lines += [
        "Paper (Table I; a different dataset build, their own mapping and split, reading unknown):",
        "",
        "| metric | mean | variance | skewness | kurtosis |",
        "|---|---|---|---|---|",
    ]
    for m, s in PAPER_TABLE_I.items():
        lines.append(f"| {m} | {s['mean']} | {s['variance']} | {s['skewness']} | {s['kurtosis']} |")
    lines += ["", "## Per category: mean distances and node counts", ""]
    cats = list(taxonomy.categories)
    lines += [
        "| estimator | category | nodes | W (a) | E (a) | W (b) | E (b) |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, label in names.items():
        for c in cats:
            pc = res[key]["per_category"][c]
            lines.append(
                f"| {label} | {c} | {pc['nodes']} | {_fmt(pc['wasserstein_indexed_mean'])} | "
                f"{_fmt(pc['energy_indexed_mean'])} | {_fmt(pc['wasserstein_samples_mean'])} | "
                f"{_fmt(pc['energy_samples_mean'])} |"
            )
    lines += [
        "",
        "Mean Wasserstein (a) averaged over the 4 categories: "
        + ", ".join(
            f"{label} {_fmt(res[key]['wasserstein_indexed_category_mean'])}"
            for key, label in names.items()
        )
        + ".",
        "",
        "## Table II: Frobenius norm of (predicted − ground-truth) room-presence correlations",
        "",
        "| category | " + " | ".join(names.values()) + " | paper |",
        "|---|" + "---|" * (len(names) + 1),
    ]
    for c in cats:
        row = [_fmt(res[k]["table_ii"][c]["frobenius"]) for k in names]
        lines.append(f"| {c} | " + " | ".join(row) + f" | {PAPER_TABLE_II.get(c, 'n/a')} |")
    lines += [
        "",
        "Correlations are Pearson r between each affordance probability and the presence (0/1) of "
        "each of the 45 classes in the node's room, over the labelled test nodes of the category; "
        "undefined entries (constant columns) count as 0. The paper's figures come from a "
        "different dataset build.",
        "",
    ]
    for p in report.get("heatmaps", []):
        lines.append(f"![{Path(p).stem}]({Path(p).name})")
    lines += ["", "## Targets (mean Wasserstein (a), averaged over the 4 categories)", ""]
    lines += ["| target | CECI | reference | ratio | met |", "|---|---|---|---|---|"]
    for t in report["targets"].values():
        lines.append(
            f"| {t['rule']} | {_fmt(t['ceci'])} | {_fmt(t['reference'])} | "
            f"{_fmt(t['ratio'], 3)} | {_fmt(bool(t['met']))} |"
        )
    if report.get("sweep"):
        lines += ["", "## Hidden/dropout sweep (validation loss, masked MSE)", ""]
        lines += sweep_table(report["sweep"])
    for title, key in (("Training", "training"), ("Sweep details", "sweep")):
        if report.get(key):
            lines += [
                "",
                f"## {title}",
                "",
                "```json",
                json.dumps(_jsonable(report[key]), indent=2),
                "```",
            ]
    return "\n".join(lines) + "\n"


def write_report(report: Mapping[str, Any], taxonomy: Taxonomy, out_dir: str | Path) -> list[Path]:
    """Write report.json, report.md and the CECI heatmaps into `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    heatmaps = save_heatmaps(report["results"]["ceci"]["table_ii"], taxonomy, out, "fig2_ceci")
    full = {**report, "heatmaps": [p.name for p in heatmaps]}
    (out / "report.json").write_text(report_json(full), encoding="utf-8")
    (out / "report.md").write_text(report_markdown(full, taxonomy), encoding="utf-8")
    return [out / "report.json", out / "report.md", *heatmaps]


class PredictorEstimator:
    """Adapts a Predictor (anything with `forward_probs`) to the Estimator protocol."""

    def __init__(self, predictor: Any):
        self.predictor = predictor

    def predict_graph(self, enc: EncodedGraph) -> np.ndarray:
        return np.asarray(self.predictor.forward_probs(enc), dtype=np.float64)


ESTIMATOR_NAMES = {
    "ceci": "CECI (GCN)",
    "class_prior": "class prior",
    "room_context": "room context (softmax regression)",
    "room_type": "room-type reference",
}


def evaluate_all(
    predictor: Any,
    train_graphs: Sequence[EncodedGraph],
    test_graphs: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
) -> dict[str, Any]:
    """Fit the baselines on `train_graphs`, evaluate them and the predictor on `test_graphs`."""
    from model.training.baselines import ClassPrior, RoomContext, RoomTypeReference

    estimators: dict[str, Estimator] = {
        "ceci": PredictorEstimator(predictor),
        "class_prior": ClassPrior.fit(train_graphs, taxonomy),
        "room_context": RoomContext.fit(train_graphs, taxonomy),
        "room_type": RoomTypeReference.fit(train_graphs, taxonomy),
    }
    results = {k: evaluate_estimator(e, test_graphs, taxonomy) for k, e in estimators.items()}
    info = predictor.info
    return {
        "checkpoint": {"name": info.name, "version": info.version, "sha256": info.sha256},
        "test_graphs": len(test_graphs),
        "estimator_names": dict(ESTIMATOR_NAMES),
        "readings": dict(READINGS),
        "results": results,
        "targets": targets(results),
        "paper": {
            "note": "published figures; a different dataset build",
            "table_i": PAPER_TABLE_I,
            "table_ii_frobenius": PAPER_TABLE_II,
        },
    }
