"""Calibration of the v2 success and room heads on out-of-fold predictions.

Each output gets a Platt map p = sigmoid(scale · z + shift) fitted on out-of-fold logits z; a
head's maps are adopted only when they lower the cross-fitted log loss.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize
from scipy.special import expit

from model.evaluation.scores import scores

HEADS = ("success", "room")


@dataclass(slots=True)
class OutOfFold:
    """A head's out-of-fold predictions: one row per (object or room), one column per output."""

    logits: np.ndarray  # float64 [n, A]
    target: np.ndarray  # float64 [n, A] in {0, 1}
    mask: np.ndarray  # bool [n, A]: entries that count (an object's own category slice)
    fold: np.ndarray  # int64 [n]

    @classmethod
    def concat(cls, parts: Sequence[OutOfFold], width: int) -> OutOfFold:
        if not parts:
            z = np.zeros((0, width))
            return cls(z, z.copy(), z.astype(bool), np.zeros(0, np.int64))
        return cls(
            np.concatenate([p.logits for p in parts]),
            np.concatenate([p.target for p in parts]),
            np.concatenate([p.mask for p in parts]),
            np.concatenate([p.fold for p in parts]),
        )


def fit_platt(z: np.ndarray, y: np.ndarray, l2: float = 1e-4) -> tuple[float, float]:
    """(scale, shift) minimizing the mean binary cross-entropy of sigmoid(scale·z + shift) vs y,
    plus `l2`·((scale − 1)² + shift²); (1, 0) when there is nothing to fit."""
    z, y = np.asarray(z, np.float64), np.asarray(y, np.float64)
    if z.size == 0 or bool(np.all(y == y[0])):
        return 1.0, 0.0

    def loss(params: np.ndarray) -> tuple[float, np.ndarray]:
        a, b = params
        t = a * z + b
        # log(1 + e^t) - y t, stably; its derivative is sigmoid(t) - y
        value = np.mean(np.logaddexp(0.0, t) - y * t) + l2 * ((a - 1) ** 2 + b**2)
        g = expit(t) - y
        grad = np.array(
            [np.mean(g * z) + 2 * l2 * (a - 1), np.mean(g) + 2 * l2 * b], dtype=np.float64
        )
        return float(value), grad

    res = minimize(loss, np.array([1.0, 0.0]), jac=True, method="L-BFGS-B")
    return float(res.x[0]), float(res.x[1])


def _entry_scores(p: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """Mean log loss, mean Brier score and ECE over the entries of p, y (any shape)."""
    s = scores(np.reshape(p, (-1, 1)), np.reshape(y, (-1, 1)))  # one entry per row
    return {"log_loss": s.log_loss, "brier": s.brier, "ece": s.ece, "entries": s.rows}


@dataclass(slots=True)
class HeadCalibration:
    """The maps of one head, whether they were adopted, and the cross-fitted evidence."""

    scale: list[float]  # [A]; all 1 when not adopted
    shift: list[float]  # [A]; all 0 when not adopted
    adopted: bool
    raw: dict[str, float] = field(default_factory=dict)  # out-of-fold scores, no calibration
    calibrated: dict[str, float] = field(default_factory=dict)  # cross-fitted
    fitted: dict[str, Any] = field(default_factory=dict)  # scale/shift fitted on all folds

    def to_dict(self) -> dict[str, Any]:
        return {
            "adopted": self.adopted,
            "scale": self.scale,
            "shift": self.shift,
            "out_of_fold_raw": self.raw,
            "out_of_fold_calibrated": self.calibrated,
            "fitted_on_all_folds": self.fitted,
        }


def _fit_all(oof: OutOfFold, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = oof.logits.shape[1]
    scale, shift = np.ones(a), np.zeros(a)
    for j in range(a):
        m = oof.mask[rows, j]
        scale[j], shift[j] = fit_platt(oof.logits[rows, j][m], oof.target[rows, j][m])
    return scale, shift


def calibrate_head(oof: OutOfFold) -> HeadCalibration:
    """Fit per-output Platt maps; adopt them when the cross-fitted log loss is lower."""
    a = oof.logits.shape[1]
    m = oof.mask
    raw_p = expit(oof.logits)
    cross = np.zeros_like(raw_p)
    for f in np.unique(oof.fold).tolist():
        train_rows = np.flatnonzero(oof.fold != f)
        test_rows = np.flatnonzero(oof.fold == f)
        scale, shift = _fit_all(oof, train_rows)
        cross[test_rows] = expit(oof.logits[test_rows] * scale + shift)
    raw, calibrated = _entry_scores(raw_p[m], oof.target[m]), _entry_scores(cross[m], oof.target[m])
    scale, shift = _fit_all(oof, np.arange(len(oof.fold)))
    adopted = calibrated["log_loss"] < raw["log_loss"]
    fitted = {"scale": scale.tolist(), "shift": shift.tolist()}
    if not adopted:
        scale, shift = np.ones(a), np.zeros(a)
    return HeadCalibration(scale.tolist(), shift.tolist(), adopted, raw, calibrated, fitted)


def scene_folds(scenes: Sequence[str], folds: int, seed: int) -> dict[str, int]:
    """Scene → fold in [0, folds): the sorted distinct scenes, shuffled by `seed`, dealt round."""
    distinct = sorted(set(scenes))
    if folds > len(distinct):
        raise ValueError(f"{folds} folds need at least {folds} train scenes, got {len(distinct)}")
    order = np.random.default_rng(np.random.SeedSequence([seed, 7919])).permutation(len(distinct))
    return {distinct[i]: k % folds for k, i in enumerate(order.tolist())}
