"""Proper scores, calibration error and the scene bootstrap, against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model.evaluation.scores import (
    SceneSums,
    bin_index,
    bootstrap_weights,
    ece_if_calibrated,
    interval,
    reliability,
    scores,
)


def test_brier_and_log_loss_sum_over_affordances() -> None:
    p = np.array([[0.9, 0.1, 0.0], [0.5, 0.5, 0.5]])
    y = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
    s = scores(p, y)
    assert s.rows == 2
    assert s.brier == pytest.approx(((0.01 + 0.01 + 0.0) + 0.75) / 2)
    eps = 1e-6
    row1 = -(math.log(0.9) + math.log(0.9) + math.log(1 - eps))
    row2 = -3 * math.log(0.5)
    assert s.log_loss == pytest.approx((row1 + row2) / 2, rel=1e-9)


def test_ece_by_hand_and_perfect_calibration() -> None:
    # bin 0.2-0.3: p 0.25 twice, one success (freq 0.5); bin 0.9-1.0: p 0.95, one success
    p = np.array([[0.25], [0.25], [0.95]])
    y = np.array([[1.0], [0.0], [1.0]])
    assert scores(p, y).ece == pytest.approx((2 / 3) * 0.25 + (1 / 3) * 0.05)
    rng = np.random.default_rng(0)
    q = rng.random((200_000, 1))
    assert scores(q, (rng.random(q.shape) < q).astype(float)).ece < 0.01


def test_ece_of_exact_and_biased_probabilities() -> None:
    def ece(p: np.ndarray, y: np.ndarray) -> float:
        return scores(p[:, None], y[:, None]).ece  # one entry per row

    p = np.array([0.05, 0.05, 0.95, 0.95])
    assert ece(p, np.array([0, 0, 1, 1])) == pytest.approx(0.05)
    assert ece(np.full(10, 0.7), np.r_[np.ones(7), np.zeros(3)]) == pytest.approx(0.0)
    assert ece(np.full(4, 0.9), np.zeros(4)) == pytest.approx(0.9)
    s = scores(np.array([[0.5], [0.5]]), np.array([[0.0], [1.0]]))
    assert s.brier == pytest.approx(0.25) and s.log_loss == pytest.approx(np.log(2))


def test_ece_of_a_calibrated_predictor_shrinks_with_the_sample_and_is_seeded() -> None:
    rng = np.random.default_rng(2)
    small, large = rng.random((300, 3)), rng.random((30_000, 3))
    floor_small = ece_if_calibrated(small, draws=100, seed=4)
    assert floor_small == ece_if_calibrated(small, draws=100, seed=4)
    floor_large = ece_if_calibrated(large, draws=20, seed=4)
    # sampling noise of the binned frequencies: about sqrt(p(1-p) / n_bin) per bin
    assert 0.01 < floor_small["median"] <= floor_small["q95"] < 0.08
    assert floor_large["q95"] < floor_small["median"] / 3
    assert math.isnan(ece_if_calibrated(np.zeros((0, 2)))["median"])


def test_a_proper_score_prefers_the_true_probability() -> None:
    rng = np.random.default_rng(1)
    truth = rng.random((50_000, 3))
    y = (rng.random(truth.shape) < truth).astype(float)
    honest = scores(truth, y)
    for bent in (np.clip(truth * 1.3, 0, 1), np.round(truth), truth**2):
        other = scores(bent, y)
        assert honest.brier < other.brier and honest.log_loss < other.log_loss


def test_bin_edges_and_reliability_bins() -> None:
    assert bin_index(np.array([0.0, 0.0999, 0.1, 0.95, 1.0])).tolist() == [0, 0, 1, 9, 9]
    rel = reliability(np.array([[0.05, 0.95]]), np.array([[0.0, 1.0]]))
    assert rel["count"] == [1, 0, 0, 0, 0, 0, 0, 0, 0, 1]
    assert rel["mean_p"][0] == pytest.approx(0.05) and rel["frequency"][9] == 1.0
    assert rel["mean_p"][4] is None


def test_scene_sums_reproduce_the_scores_and_weight_scenes() -> None:
    rng = np.random.default_rng(2)
    p = rng.random((40, 3))
    y = (rng.random((40, 3)) < 0.4).astype(float)
    scene = rng.integers(0, 5, size=40)
    sums = SceneSums.of(p, y, scene, 5)
    once = sums.under(np.ones((1, 5)))
    direct = scores(p, y)
    assert once["brier"][0] == pytest.approx(direct.brier)
    assert once["log_loss"][0] == pytest.approx(direct.log_loss)
    assert once["ece"][0] == pytest.approx(direct.ece)
    # scene 3 drawn twice and scene 0 not at all = the scores of that resampled set
    w = np.array([[0.0, 1.0, 1.0, 2.0, 1.0]])
    rows = np.concatenate([np.flatnonzero(scene == s) for s in (1, 2, 3, 3, 4)])
    resampled = scores(p[rows], y[rows])
    got = sums.under(w)
    assert got["brier"][0] == pytest.approx(resampled.brier)
    assert got["ece"][0] == pytest.approx(resampled.ece)


def test_bootstrap_weights_are_seeded_resamples() -> None:
    w = bootstrap_weights(36, 1000, seed=7)
    assert w.shape == (1000, 36) and (w.sum(axis=1) == 36).all()
    assert np.array_equal(w, bootstrap_weights(36, 1000, seed=7))
    assert not np.array_equal(w, bootstrap_weights(36, 1000, seed=8))
    lo, hi = interval(np.arange(1001, dtype=float))
    assert (lo, hi) == pytest.approx((25.0, 975.0))
    assert all(math.isnan(v) for v in interval(np.array([np.nan])))
