"""The label evaluation on HM3D: label evidence, the open vocabulary and explanations."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from model.data.dataset import (
    DatasetConfig,
    build_ground_truth_graphs,
    resolve_hm3d_paths,
    split_scenes,
)
from model.data.encoding import encode_graph
from model.data.hm3d import read_regions, read_splits
from model.evaluation.label_report import markdown
from model.evaluation.paper_tables import wasserstein_indexed
from model.evaluation.scores import brier_rows
from model.graph.scene_graph import Edge, Layer, Node, SceneGraph
from model.nn.predictor import Predictor
from model.paths import data_dir
from model.taxonomy.label_evidence import pool
from model.taxonomy.open_vocab import DEFAULT_THRESHOLD, OpenVocabulary, leave_one_out
from model.taxonomy.raw_mapping import DROP
from model.taxonomy.taxonomy import label_key

WEIGHT_GRID = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
SEED = 0


def load_splits(root: Path, predictor: Predictor) -> dict[str, list[SceneGraph]]:
    """The ground-truth SceneGraphs of the validation and test scenes (as `ceci dataset build`)."""
    zip_path, meta_path = resolve_hm3d_paths(root)
    graphs = build_ground_truth_graphs(
        read_regions(zip_path), predictor.mapping, predictor.taxonomy
    )
    cfg = DatasetConfig()
    scenes, _ = split_scenes(read_splits(meta_path), graphs, cfg.val_fraction, cfg.seed)
    return {s: [graphs[k] for k in scenes[s]] for s in ("val", "test")}


def _rows(predictor: Predictor, graphs: Sequence[SceneGraph]) -> dict[str, Any]:
    """Per category node of `graphs`: its context estimate, labelled estimate, truth, source."""
    tax, mapping = predictor.taxonomy, predictor.mapping
    out: dict[str, list[Any]] = {k: [] for k in ("ctx", "lab", "truth", "has", "source", "cat")}
    out["raw"], identical = [], 0
    for g in graphs:
        ctx = predictor.predict(g)
        lab = predictor.predict(g, use_labels=True)
        identical += int(predictor.predict(g, use_labels=False) == ctx)
        enc = encode_graph(g, tax, mapping, with_targets=True)
        assert enc.target is not None and enc.has_target is not None
        row = {nid: i for i, nid in enumerate(enc.node_ids)}
        slices = list(tax.output_slices.values())
        for nid, dist in ctx.affordances.items():
            i = row[nid]
            s = slices[int(enc.category[i])]
            out["ctx"].append(list(dist.values()))
            out["lab"].append(list(lab.affordances[nid].values()))
            out["truth"].append(enc.target[i, s].tolist())
            out["has"].append(bool(enc.has_target[i]))
            out["source"].append(lab.sources[nid])
            out["cat"].append(ctx.categories[nid])
            out["raw"].append(g.node(nid).raw_label)
    out["identical_graphs"] = [identical, len(graphs)]
    return out


def _metrics(pred: list[list[float]], truth: list[list[float]], cats: list[str]) -> dict[str, Any]:
    """Mean W(a) and Brier, pooled and per category (rows of a category share a width)."""
    per: dict[str, Any] = {}
    w_all, b_all = [], []
    for cat in sorted(set(cats)):
        idx = [i for i, c in enumerate(cats) if c == cat]
        p = np.asarray([pred[i] for i in idx])
        t = np.asarray([truth[i] for i in idx])
        w, b = wasserstein_indexed(p, t), brier_rows(p, t)
        w_all.append(w)
        b_all.append(b)
        per[cat] = {"nodes": len(idx), "w_a": float(w.mean()), "brier": float(b.mean())}
    w, b = np.concatenate(w_all), np.concatenate(b_all)
    return {
        "nodes": len(w),
        "w_a": float(w.mean()),
        "brier": float(b.mean()),
        "w_a_category_mean": float(np.mean([v["w_a"] for v in per.values()])),
        "per_category": per,
    }


def label_evidence_report(predictor: Predictor, graphs: Sequence[SceneGraph]) -> dict[str, Any]:
    r = _rows(predictor, graphs)
    has = [i for i, h in enumerate(r["has"]) if h]
    sel = lambda key, idx: [r[key][i] for i in idx]  # noqa: E731
    informative = [i for i, s in enumerate(r["source"]) if s != "context"]
    rest = [i for i, s in enumerate(r["source"]) if s == "context"]
    changed_rest = sum(r["ctx"][i] != r["lab"][i] for i in rest)
    ctx = _metrics(sel("ctx", has), sel("truth", has), sel("cat", has))
    lab = _metrics(sel("lab", has), sel("truth", has), sel("cat", has))
    return {
        "category_nodes": len(r["source"]),
        "informative_nodes": len(informative),
        "informative_share": len(informative) / max(len(r["source"]), 1),
        "sources": {s: r["source"].count(s) for s in sorted(set(r["source"]))},
        "labelled_nodes": len(has),
        "labelled_and_informative": sum(r["source"][i] != "context" for i in has),
        "context_only": ctx,
        "with_labels": lab,
        "ratio_w_a": ctx["w_a"] / max(lab["w_a"], 1e-12),
        "ratio_brier": ctx["brier"] / max(lab["brier"], 1e-12),
        "uninformative_changed": changed_rest,
        "use_labels_false_identical_graphs": r["identical_graphs"],
    }


def office_chair_report(predictor: Predictor, graphs: Sequence[SceneGraph]) -> dict[str, Any]:
    """Add an "office chair" to every room (all at once) of every graph; P(dragged) either way."""
    ctx_p, lab_p = [], []
    for g in graphs:
        rooms = [n.id for n in g.nodes_in(Layer.ROOM)]
        added = [Node(f"office_chair@{r}", Layer.OBJECT, "office chair") for r in rooms]
        edges = [Edge(r, n.id) for r, n in zip(rooms, added, strict=True)]
        g2 = SceneGraph([*g.nodes, *added], [*g.edges, *edges], g.metadata)
        ctx = predictor.predict(g2)
        lab = predictor.predict(g2, use_labels=True)
        ctx_p += [ctx.affordances[n.id]["dragged"] for n in added]
        lab_p += [lab.affordances[n.id]["dragged"] for n in added]
    return {
        "rooms": len(lab_p),
        "context_only": {"min": min(ctx_p), "median": statistics.median(ctx_p), "max": max(ctx_p)},
        "with_labels": {"min": min(lab_p), "median": statistics.median(lab_p), "max": max(lab_p)},
        "share_at_least_0.9": sum(p >= 0.9 for p in lab_p) / len(lab_p),
    }


def hidden_name_evidence(
    predictor: Predictor, vocab: OpenVocabulary, rows: dict[str, Any], weights: Sequence[float]
) -> dict[str, Any]:
    """W(a) and Brier on labelled nodes when each raw name is hidden from the mapping."""
    v = vocab.vectors
    sims = v @ v.T  # [M, M]
    np.fill_diagonal(sims, -np.inf)
    nn, best = sims.argmax(axis=1), sims.max(axis=1)
    index = {label_key(e.raw_name): i for i, e in enumerate(vocab.entries)}
    has = [i for i, h in enumerate(rows["has"]) if h]
    ann, found = [], []
    for i in has:
        e = index[label_key(rows["raw"][i])]
        m = vocab.entries[int(nn[e])]
        cls = vocab.entries[e].cls
        ok = best[e] >= vocab.threshold and m.cls == cls and m.cls != DROP and m.affordances
        found.append(bool(ok))
        gt = predictor.mapping.ground_truth(m) if ok else None
        ann.append(list(gt) if gt is not None else rows["truth"][i])
    ctx = [rows["ctx"][i] for i in has]
    truth = [rows["truth"][i] for i in has]
    cats = [rows["cat"][i] for i in has]
    out: dict[str, Any] = {"labelled_nodes": len(has), "with_evidence": sum(found), "grid": []}
    for w in weights:
        pred = [
            pool(np.asarray(c), np.asarray(a), np.asarray(w), 1e-3).tolist() if f else c
            for c, a, f in zip(ctx, ann, found, strict=True)
        ]
        met = _metrics(pred, truth, cats)
        out["grid"].append({"weight": w, "w_a": met["w_a"], "brier": met["brier"]})
    return out


def faithfulness_report(
    predictor: Predictor, graphs: Sequence[SceneGraph], seed: int = SEED
) -> dict[str, Any]:
    """Top-attributed vs random deletion, recomputed by removing the node (context only)."""
    rng = np.random.default_rng(seed)
    layers = predictor.labels
    bound = layers.explain_config
    layers.explain_config = replace(bound, max_nodes=max(len(g.nodes) for g in graphs))
    try:
        return _faithfulness(predictor, graphs, rng)
    finally:
        layers.explain_config = bound


def _faithfulness(
    predictor: Predictor, graphs: Sequence[SceneGraph], rng: np.random.Generator
) -> dict[str, Any]:
    top_moves, rand_moves, agree, times_plain, times_explain = [], [], [], [], []
    for g in graphs:
        t0 = time.perf_counter()
        plain = predictor.predict(g)
        t1 = time.perf_counter()
        ex = predictor.predict(g, explain=True)
        t2 = time.perf_counter()
        times_plain.append(t1 - t0)
        times_explain.append(t2 - t1)
        objects = [n.id for n in g.nodes_in(Layer.OBJECT)]
        for nid, expl in ex.explanations.items():
            if not expl.reasons:
                continue
            top = expl.reasons[0]
            others = [o for o in objects if o != nid]
            rand = others[int(rng.integers(len(others)))]
            base = np.asarray(list(plain.success[nid].values()))
            moves = []
            for who in (top.node, rand):
                without = _without(g, who)
                after = np.asarray(list(predictor.predict(without).success[nid].values()))
                moves.append(0.5 * float(np.abs(base - after).sum()))
            top_moves.append(moves[0])
            rand_moves.append(moves[1])
            agree.append(abs(moves[0] - top.size))
    ratios = [e / p for e, p in zip(times_explain, times_plain, strict=True)]
    return {
        "targets": len(top_moves),
        "top_mean_move": float(np.mean(top_moves)),
        "random_mean_move": float(np.mean(rand_moves)),
        "ratio": float(np.mean(top_moves)) / max(float(np.mean(rand_moves)), 1e-12),
        "max_attribution_error": float(max(agree)),
        "graphs": len(graphs),
        "graph_nodes_median": statistics.median(len(g.nodes) for g in graphs),
        "graph_nodes_max": max(len(g.nodes) for g in graphs),
        "explain_max_ms": max(times_explain) * 1e3,
        "explain_vs_plain_median_ratio": statistics.median(ratios),
        "plain_median_ms": statistics.median(times_plain) * 1e3,
        "explain_median_ms": statistics.median(times_explain) * 1e3,
    }


def _without(g: SceneGraph, node_id: str) -> SceneGraph:
    nodes = [n for n in g.nodes if n.id != node_id]
    edges = [e for e in g.edges if node_id not in (e.source, e.target)]
    return SceneGraph(nodes, edges, g.metadata)


def run(root: Path, predictor: Predictor) -> dict[str, Any]:
    splits = load_splits(root, predictor)
    vocab = OpenVocabulary.load(predictor.mapping, DEFAULT_THRESHOLD)
    report: dict[str, Any] = {
        "label_config": {
            "weight": predictor.labels.label_config.weight,
            "open_vocab_weight": predictor.labels.label_config.open_vocab_weight,
            "floor": predictor.labels.label_config.floor,
            "open_vocab_threshold": DEFAULT_THRESHOLD,
        },
        "scenes": {k: len(v) for k, v in splits.items()},
    }
    report["labels"] = label_evidence_report(predictor, splits["test"])
    report["office_chair"] = office_chair_report(predictor, splits["test"])
    report["open_vocab_loo"] = leave_one_out(vocab)
    val_rows, test_rows = _rows(predictor, splits["val"]), _rows(predictor, splits["test"])
    fit = hidden_name_evidence(predictor, vocab, val_rows, WEIGHT_GRID)
    best = min(fit["grid"], key=lambda r: r["brier"])  # a proper scoring rule; W(a) is not
    test = hidden_name_evidence(predictor, vocab, test_rows, [0.0, best["weight"]])
    report["open_vocab_evidence"] = {"val": fit, "best_weight": best["weight"], "test": test}
    report["explain"] = faithfulness_report(predictor, splits["test"])
    return report


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, default=None, help="data root (default: ../shared/data)"
    )
    parser.add_argument("--out", type=Path, default=Path("reports"), help="output folder")
    args = parser.parse_args(argv)
    root = data_dir(args.data)
    if root is None:
        parser.error("no data: pass --data or set CECI_DATA_DIR")
    import torch

    torch.set_num_threads(1)
    predictor = Predictor.from_checkpoint()
    report = run(root, predictor)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "labels.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    (args.out / "labels.md").write_text(markdown(report), encoding="utf-8")
    print(f"wrote {args.out / 'labels.md'} and {args.out / 'labels.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
