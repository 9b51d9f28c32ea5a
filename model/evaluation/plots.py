"""The report's figures: the paper's Fig. 2 correlation heatmaps and reliability diagrams."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from model.files import atomic_output
from model.taxonomy.taxonomy import Taxonomy

DPI = 100
# One colour and marker per estimator key, so every figure draws an estimator the same way.
STYLE = {
    "ceci": ("#d62728", "o"),
    "ceci_independence": ("#ff9896", "v"),
    "previous": ("#1f77b4", "s"),
    "class_prior": ("#7f7f7f", "^"),
    "room_context": ("#2ca02c", "D"),
    "room_type": ("#9467bd", "P"),
    "base_rate": ("#8c564b", "X"),
    "observed_base_rate": ("#e377c2", "*"),
}


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_heatmaps(
    table_ii: Mapping[str, Mapping[str, Any]], taxonomy: Taxonomy, out_dir: Path, prefix: str
) -> list[Path]:
    """The paper's Fig. 2: per category, predicted (top) and GT (bottom) correlation heatmaps."""
    plt = _pyplot()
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
        with atomic_output(p) as f:
            fig.savefig(f, format="png", dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def save_reliability(
    reliability: Mapping[str, Mapping[str, Mapping[str, Any]]],
    labels: Mapping[str, str],
    title: str,
    path: Path,
    histogram_of: str = "ceci",
) -> Path:
    """Reliability diagrams per category, one line per estimator, with the share of
    `histogram_of`'s predictions per bin under each panel."""
    plt = _pyplot()
    cats = list(next(iter(reliability.values())))
    fig = plt.figure(figsize=(12, 9.6), constrained_layout=True)
    grid = fig.add_gridspec(4, 2, height_ratios=[3, 1, 3, 1])
    for k, cat in enumerate(cats):
        row, col = 2 * (k // 2), k % 2
        ax = fig.add_subplot(grid[row, col])
        hist = fig.add_subplot(grid[row + 1, col], sharex=ax)
        ax.plot([0, 1], [0, 1], color="black", lw=0.8, ls="--", label="perfectly calibrated")
        for est, per_cat in reliability.items():
            rel = per_cat[cat]
            pts = [
                (m, f)
                for m, f in zip(rel["mean_p"], rel["frequency"], strict=True)
                if m is not None and f is not None
            ]
            if not pts:
                continue
            colour, marker = STYLE.get(est, ("#17becf", "."))
            xs, ys = zip(*pts, strict=True)
            ax.plot(
                xs,
                ys,
                color=colour,
                marker=marker,
                ms=5,
                lw=1.4,
                label=labels.get(est, est),
                zorder=3 if est == histogram_of else 2,
            )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(cat, fontsize=12)
        ax.set_ylabel("observed frequency", fontsize=10)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=9, labelbottom=False)
        rel = reliability.get(histogram_of, next(iter(reliability.values())))[cat]
        counts = np.asarray(rel["count"], dtype=np.float64)
        share = counts / counts.sum() if counts.sum() else counts
        hist.bar(np.asarray(rel["lower"]) + 0.05, share, width=0.09, color="#d62728", alpha=0.6)
        hist.set_ylabel("share", fontsize=9)
        hist.set_xlabel("predicted probability", fontsize=10)
        hist.tick_params(labelsize=9)
        hist.set_ylim(0, 1)
    handles, names = fig.axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=3, fontsize=10)
    fig.suptitle(title, fontsize=13)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_output(path) as f:
        fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=DPI)
    plt.close(fig)
    return path
