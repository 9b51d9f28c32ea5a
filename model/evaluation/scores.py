"""Proper scores and calibration against binary outcomes, and the scene bootstrap.

For p, y float64 [M, k] (rows: items; columns: a category's affordances), averaged over rows:
Brier Σ_a (p_a − y_a)²; log loss Σ_a −[y_a log p_a + (1 − y_a) log(1 − p_a)], p clipped to
[EPS, 1 − EPS]; ECE over all M·k pairs in BINS equal-width bins of p,
Σ_b (n_b / n)·|mean p_b − mean y_b|.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPS = 1e-6  # log loss clips probabilities to [EPS, 1 - EPS]
BINS = 10  # equal-width calibration bins over [0, 1]


def brier_rows(p: np.ndarray, y: np.ndarray) -> np.ndarray:
    """float64 [M]: Σ_a (p_a − y_a)² per row of p, y [M, k]."""
    return np.sum((p - y) ** 2, axis=1)


def log_loss_rows(p: np.ndarray, y: np.ndarray) -> np.ndarray:
    """float64 [M]: Σ_a binary cross-entropy per row of p, y [M, k] (p clipped to EPS)."""
    q = np.clip(p, EPS, 1.0 - EPS)
    return -np.sum(y * np.log(q) + (1.0 - y) * np.log1p(-q), axis=1)


def bin_index(p: np.ndarray, bins: int = BINS) -> np.ndarray:
    """int64, p's shape: the calibration bin of each probability (1.0 falls in the last)."""
    return np.minimum((np.asarray(p) * bins).astype(np.int64), bins - 1)


def bin_sums(p: np.ndarray, y: np.ndarray, bins: int = BINS) -> np.ndarray:
    """float64 [3, bins]: per bin Σp, Σy and the pair count, over every entry of p, y."""
    b = bin_index(p, bins).ravel()
    out = np.zeros((3, bins))
    np.add.at(out[0], b, np.ravel(p))
    np.add.at(out[1], b, np.ravel(y))
    np.add.at(out[2], b, 1.0)
    return out


def ece_from_bins(sums: np.ndarray) -> float:
    """ECE from `bin_sums` [3, bins]: Σ_b |Σp_b − Σy_b| / n (NaN for no pairs)."""
    n = sums[2].sum()
    return float(np.abs(sums[0] - sums[1]).sum() / n) if n > 0 else float("nan")


@dataclass(frozen=True, slots=True)
class Scores:
    """One estimator's scores on one set of rows."""

    rows: int
    brier: float
    log_loss: float
    ece: float

    def to_dict(self) -> dict[str, float | int]:
        return {"rows": self.rows, "brier": self.brier, "log_loss": self.log_loss, "ece": self.ece}


def scores(p: np.ndarray, y: np.ndarray, bins: int = BINS) -> Scores:
    """Brier, log loss and ECE of p against y [M, k]."""
    if p.shape[0] == 0:
        return Scores(0, float("nan"), float("nan"), float("nan"))
    return Scores(
        int(p.shape[0]),
        float(brier_rows(p, y).mean()),
        float(log_loss_rows(p, y).mean()),
        ece_from_bins(bin_sums(p, y, bins)),
    )


def ece_if_calibrated(
    p: np.ndarray, draws: int = 200, seed: int = 0, bins: int = BINS
) -> dict[str, float]:
    """Median and 95th percentile of the ECE of a perfectly calibrated predictor with these p [M, k]
    (y ~ Bernoulli(p), `draws` seeded times)."""
    if p.size == 0:
        return {"median": float("nan"), "q95": float("nan"), "draws": draws}
    rng = np.random.default_rng(seed)
    values = [
        ece_from_bins(bin_sums(p, (rng.random(p.shape) < p).astype(np.float64), bins))
        for _ in range(draws)
    ]
    return {
        "median": float(np.median(values)),
        "q95": float(np.quantile(values, 0.95)),
        "draws": draws,
    }


def reliability(p: np.ndarray, y: np.ndarray, bins: int = BINS) -> dict[str, list[float | None]]:
    """Per bin: mean p, observed frequency (None for an empty bin) and pair count."""
    s = bin_sums(p, y, bins)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p, freq = s[0] / s[2], s[1] / s[2]
    return {
        "lower": [i / bins for i in range(bins)],
        "mean_p": [None if c == 0 else float(v) for v, c in zip(mean_p, s[2], strict=True)],
        "frequency": [None if c == 0 else float(v) for v, c in zip(freq, s[2], strict=True)],
        "count": [int(c) for c in s[2]],
    }


@dataclass(frozen=True, slots=True)
class SceneSums:
    """Per-scene sums: rows, brier, log_loss float64 [S]; bins float64 [S, 3, BINS]."""

    rows: np.ndarray
    brier: np.ndarray
    log_loss: np.ndarray
    bins: np.ndarray

    @classmethod
    def of(
        cls, p: np.ndarray, y: np.ndarray, scene: np.ndarray, scenes: int, bins: int = BINS
    ) -> SceneSums:
        """From p, y [M, k] and the scene index of each row, int64 [M] in [0, scenes)."""
        rows = np.bincount(scene, minlength=scenes).astype(np.float64)  # [S]
        brier = np.bincount(scene, weights=brier_rows(p, y), minlength=scenes)  # [S]
        loss = np.bincount(scene, weights=log_loss_rows(p, y), minlength=scenes)  # [S]
        per = np.zeros((scenes, 3, bins))  # [S, 3, bins]
        flat = (np.asarray(scene)[:, None] * bins + bin_index(p, bins)).ravel()  # [M·k]
        for j, values in enumerate((np.ravel(p), np.ravel(y), np.ones(p.size))):
            per[:, j, :] = np.bincount(flat, weights=values, minlength=scenes * bins).reshape(
                scenes, bins
            )
        return cls(rows, brier, loss, per)

    def under(self, weights: np.ndarray) -> dict[str, np.ndarray]:
        """Each score [B] under scene weights [B, S] (a draw's count of each scene)."""
        n = weights @ self.rows  # [B]
        binned = np.einsum("bs,sjk->bjk", weights, self.bins)  # [B, 3, bins]
        with np.errstate(invalid="ignore", divide="ignore"):
            return {
                "brier": (weights @ self.brier) / n,
                "log_loss": (weights @ self.log_loss) / n,
                "ece": np.abs(binned[:, 0] - binned[:, 1]).sum(axis=1) / binned[:, 2].sum(axis=1),
            }


def bootstrap_weights(scenes: int, draws: int, seed: int) -> np.ndarray:
    """float64 [draws, scenes]: how often each scene is drawn when `scenes` scenes are drawn
    with replacement, per bootstrap draw (seeded)."""
    rng = np.random.default_rng(seed)
    return rng.multinomial(scenes, np.full(scenes, 1.0 / scenes), size=draws).astype(np.float64)


def interval(values: np.ndarray, level: float = 0.95) -> tuple[float, float]:
    """The central `level` percentile interval of the finite draws."""
    v = values[np.isfinite(values)]
    if v.size == 0:
        return float("nan"), float("nan")
    lo, hi = np.percentile(v, [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)
