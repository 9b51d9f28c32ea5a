"""Scores on hidden objects with some revealed: the reveal, the two calibration checks (their
power and their null), the counting baseline, and the whole table on tiny scenes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import expit, logit

from model.evaluation.object_baselines import ClassPrior
from model.evaluation.proper_scores import Records
from model.evaluation.revealed import (
    NeighbourRate,
    bias_check,
    calibration_holds,
    recalibration_slope,
    reveal_rng,
    revealed_outcomes,
    revealed_scores,
    slope_check,
)
from model.evaluation.scores import bootstrap_weights
from model.evaluation.truth import labelled_rows
from tests.model import tiny_scenes as fx


@pytest.fixture(scope="module")
def graphs() -> list:  # type: ignore[type-arg]
    tax = fx.taxonomy()
    return fx.graphs(8, 3, tax, fx.raw_mapping(tax))


def test_a_reveal_splits_the_labelled_objects_into_known_and_hidden(graphs: list) -> None:  # type: ignore[type-arg]
    tax, g = fx.taxonomy(), graphs[0]
    labelled = set(labelled_rows(g).tolist())
    for fraction in (0.0, 0.5, 1.0):
        out, hidden = revealed_outcomes(g, tax, fraction, reveal_rng(0, g.scene_id, fraction, 0))
        shown = set(np.flatnonzero(out.known.any(axis=1)).tolist())
        assert shown | set(hidden.tolist()) == labelled and not shown & set(hidden.tolist())
        assert not (out.afforded & ~out.known).any()
    assert not revealed_outcomes(g, tax, 0.0, reveal_rng(0, "s", 0.0, 0))[0].known.any()
    assert revealed_outcomes(g, tax, 1.0, reveal_rng(0, "s", 1.0, 0))[1].size == 0


def _records(p: np.ndarray, y: np.ndarray, scenes: int) -> Records:
    scene = np.arange(p.shape[0]) % scenes
    return Records(p, y, scene, np.ones(p.shape[0], bool))


def test_calibrated_predictions_pass_both_checks_and_miscalibrated_fail() -> None:
    rng = np.random.default_rng(0)
    p = rng.uniform(0.05, 0.95, size=(3000, 3))
    y = (rng.random(p.shape) < p).astype(float)
    weights = bootstrap_weights(30, 300, 0)
    fine = _records(p, y, 30)
    assert all(v["holds"] for v in bias_check(fine, weights, ["a", "b", "c"]).values())
    assert slope_check(fine, weights)["holds"]
    # labels from a sharper truth: the predictions are under-confident, slope > 1
    sharp = (rng.random(p.shape) < expit(2.0 * logit(p))).astype(float)
    s = slope_check(_records(p, sharp, 30), weights)
    assert not s["holds"] and s["low"] > 1.0 and s["slope"] == pytest.approx(2.0, abs=0.3)
    biased = _records(np.clip(p + 0.1, 0, 1), y, 30)
    assert not any(v["holds"] for v in bias_check(biased, weights, ["a", "b", "c"]).values())


def test_the_slope_under_unit_weights_is_the_plain_logistic_fit() -> None:
    rng = np.random.default_rng(1)
    p = rng.uniform(0.1, 0.9, 4000)
    y = (rng.random(p.size) < expit(0.5 * logit(p))).astype(float)
    (b,) = recalibration_slope(p, y, np.ones((1, p.size)))
    assert b == pytest.approx(0.5, abs=0.1)


def test_neighbour_rate_follows_the_revealed_objects_of_the_room(graphs: list) -> None:  # type: ignore[type-arg]
    tax, g = fx.taxonomy(), graphs[1]
    prior = ClassPrior.fit(graphs, tax)
    none, _ = revealed_outcomes(g, tax, 0.0, reveal_rng(0, "x", 0.0, 0))
    est = NeighbourRate(prior)
    assert np.allclose(est(g, none), prior.success_graph(g))  # nothing known: the prior
    out, _ = revealed_outcomes(g, tax, 1.0, reveal_rng(0, "x", 1.0, 0))
    p = est(g, out)
    i = labelled_rows(g)[0]
    sl = list(tax.output_slices.values())[int(g.category[i])]
    # everything known: each object's estimate moves from the prior toward its room's rate
    assert not np.allclose(p[i, sl], prior.success_graph(g)[i, sl])
    assert ((p >= 0) & (p <= 1)).all()


def test_revealed_scores_score_hidden_objects_at_each_share(graphs: list) -> None:  # type: ignore[type-arg]
    tax = fx.taxonomy()
    prior = ClassPrior.fit(graphs[:4], tax)
    est = {
        "ceci": NeighbourRate(prior),
        "class_prior": lambda g, _: prior.success_graph(g),
    }
    r = revealed_scores(
        est, graphs[4:], tax, fractions=(0.0, 0.5), reveal_draws=2, draws=50, checked=("ceci",)
    )
    zero, half = r["levels"]["0"], r["levels"]["0.5"]
    assert zero["scores"]["ceci"]["mean"]["rows"] == sum(labelled_rows(g).size for g in graphs[4:])
    # at 50%, about half the labelled objects are scored, twice (two reveals)
    assert 0 < half["scores"]["ceci"]["mean"]["rows"] < 2 * zero["scores"]["ceci"]["mean"]["rows"]
    # at 0% the counting rule is the prior itself: no difference
    diff = zero["differences"]["class_prior"]["mean"]["brier"]
    assert diff["difference"] == pytest.approx(0.0, abs=1e-12)
    assert set(zero["bias"]["ceci"]) == set(tax.categories) == set(zero["slope"]["ceci"])
    assert isinstance(calibration_holds(r, "0"), bool)
