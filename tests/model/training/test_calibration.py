"""Platt maps, cross-fitted adoption and scene folds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit

from model.training.calibration import OutOfFold, calibrate_head, fit_platt, scene_folds


def test_fit_platt_recovers_the_map_that_generated_the_labels() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(0, 2, 40_000)
    y = (rng.random(z.size) < expit(0.5 * z - 0.7)).astype(float)
    a, b = fit_platt(z, y, l2=0.0)
    assert a == pytest.approx(0.5, abs=0.03) and b == pytest.approx(-0.7, abs=0.05)
    assert fit_platt(z, np.ones_like(z)) == (1.0, 0.0)  # nothing to fit
    assert fit_platt(np.zeros(0), np.zeros(0)) == (1.0, 0.0)


def _oof(scale: float, shift: float, n: int = 6_000, seed: int = 1) -> OutOfFold:
    rng = np.random.default_rng(seed)
    z = rng.normal(0, 2, (n, 3))
    y = (rng.random(z.shape) < expit(scale * z + shift)).astype(float)
    mask = np.ones(z.shape, dtype=bool)
    mask[: n // 3, 2] = False  # entries outside an object's category do not count
    return OutOfFold(z, y, mask, np.arange(n) % 4)


def test_a_miscalibrated_head_adopts_its_maps() -> None:
    c = calibrate_head(_oof(0.4, 0.8))
    assert c.adopted
    assert c.calibrated["log_loss"] < c.raw["log_loss"] and c.calibrated["ece"] < c.raw["ece"]
    assert c.scale == pytest.approx([0.4] * 3, abs=0.06)
    assert c.shift == pytest.approx([0.8] * 3, abs=0.1)


def test_a_calibrated_head_keeps_the_identity() -> None:
    c = calibrate_head(_oof(1.0, 0.0))
    assert not c.adopted
    assert c.scale == [1.0] * 3 and c.shift == [0.0] * 3
    assert c.fitted["scale"] == pytest.approx([1.0] * 3, abs=0.1)  # what was found, recorded
    assert set(c.to_dict()) >= {"adopted", "out_of_fold_raw", "out_of_fold_calibrated"}
    assert c.raw["entries"] == c.calibrated["entries"] == 6_000 * 3 - 2_000  # masked out: 2,000
    assert set(c.raw) == {"log_loss", "brier", "ece", "entries"}


def test_scene_folds_deal_scenes_evenly_and_seeded() -> None:
    scenes = [f"s{i}" for i in range(11)] * 3
    folds = scene_folds(scenes, 5, seed=0)
    assert sorted(folds) == sorted(set(scenes))
    assert sorted(np.bincount(list(folds.values()))) == [2, 2, 2, 2, 3]
    assert folds == scene_folds(list(reversed(scenes)), 5, seed=0)
    assert folds != scene_folds(scenes, 5, seed=1)
    with pytest.raises(ValueError, match="at least 5"):
        scene_folds(["a", "b"], 5, seed=0)
