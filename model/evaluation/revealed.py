"""Scores on hidden objects when some objects' truth is known: a seeded share of each test graph's
labelled objects is revealed (as named sub-categories or inspections are), and every estimator
is scored on the others. Calibration is checked by two tests with power on 36 scenes: per
affordance, the scene-bootstrap interval of mean(y − p) holds 0; per category, that of the
recalibration slope (logistic regression of y on logit p) holds 1."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy.special import expit, logit

from model.data.encoding import EncodedGraph
from model.evaluation.proper_scores import Records, differences, score_table, stack
from model.evaluation.scores import EPS, bootstrap_weights, interval
from model.evaluation.truth import labelled_rows, object_truth
from model.nn.evidence import KnownOutcomes
from model.taxonomy.taxonomy import Taxonomy

REVEALED = (0.0, 0.1, 0.3, 0.5)  # shares of the labelled objects revealed
REVEAL_DRAWS = 5  # seeded reveals per scene and share
SLOPE_DRAWS = 400  # bootstrap draws of the recalibration slope (Newton's method, all at once)

# An estimator: success float64 [N, A] of a graph, knowing outcomes (bool [N, A] each).
KnowingEstimator = Callable[[EncodedGraph, KnownOutcomes], np.ndarray]


def reveal_rng(seed: int, scene: str, fraction: float, draw: int) -> np.random.Generator:
    """The generator of one reveal of one scene: seeded by (seed, scene, share, draw)."""
    key = hashlib.sha256(f"{scene}|{fraction:g}".encode()).digest()[:8]
    return np.random.default_rng(
        np.random.SeedSequence([seed, int.from_bytes(key, "little"), draw])
    )


def revealed_outcomes(
    enc: EncodedGraph, taxonomy: Taxonomy, fraction: float, rng: np.random.Generator
) -> tuple[KnownOutcomes, np.ndarray]:
    """Each labelled object's truth known with probability `fraction`: the outcomes (bool [N, A]
    each, own slice) and the hidden labelled rows, int64 [H]."""
    rows = labelled_rows(enc)
    shown = rng.random(rows.size) < fraction  # [L]
    out = KnownOutcomes.none(enc.num_nodes, taxonomy.num_outputs)
    slices = list(taxonomy.output_slices.values())
    y = object_truth(enc) > 0  # [N, A]
    for i in rows[shown].tolist():
        sl = slices[int(enc.category[i])]
        out.known[i, sl] = True
        out.afforded[i, sl] = y[i, sl]
    return out, rows[~shown]


def hidden_records(
    estimators: Mapping[str, KnowingEstimator],
    tests: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    fraction: float,
    draws: int,
    seed: int,
) -> dict[str, dict[str, Records]]:
    """Per estimator and category, (p, y, scene) of the hidden labelled objects over `draws`
    reveals of every test graph."""
    slices = list(taxonomy.output_slices.values())
    parts: dict[str, dict[int, list[Records]]] = {
        e: {c: [] for c in range(len(slices))} for e in estimators
    }
    for s, g in enumerate(tests):
        y = object_truth(g)
        for d in range(draws if fraction > 0 else 1):
            outcomes, hidden = revealed_outcomes(
                g, taxonomy, fraction, reveal_rng(seed, g.scene_id, fraction, d)
            )
            for name, est in estimators.items():
                p = est(g, outcomes)  # [N, A]
                for c, sl in enumerate(slices):
                    r = hidden[g.category[hidden] == c]
                    if r.size:
                        ones = np.ones(r.size, bool)
                        parts[name][c].append(Records(p[r, sl], y[r, sl], np.full(r.size, s), ones))
    return {
        e: {
            name: stack(per[c], slices[c].stop - slices[c].start)
            for c, name in enumerate(taxonomy.categories)
        }
        for e, per in parts.items()
    }


class NeighbourRate:
    """A counting baseline on the same revealed truth: per hidden object and affordance, the rate
    among the revealed objects of its category in its room, shrunk toward that in its building,
    shrunk toward the class prior: (p_r + β·q_b) / (k_r + β), q_b = (p_b + α·prior) / (k_b + α)
    (p, k: revealed afforders and revealed objects)."""

    def __init__(self, prior: Any, alpha: float = 2.0, beta: float = 2.0):
        self.prior, self.alpha, self.beta = prior, alpha, beta

    def __call__(self, enc: EncodedGraph, outcomes: KnownOutcomes) -> np.ndarray:
        prior = self.prior.success_graph(enc)  # [N, A]
        known = outcomes.known.astype(np.float64)  # [N, A]
        pos = known * outcomes.afforded
        n, a = known.shape
        room = np.where(enc.room >= 0, enc.room, n)  # [N]: room row, n for none

        def per_room(v: np.ndarray) -> np.ndarray:  # [N + 1, A]: sums per room row
            out = np.zeros((n + 1, a))
            np.add.at(out, room, v)
            return out

        k_b, p_b = known.sum(axis=0), pos.sum(axis=0)  # [A]: one building per graph
        k_r, p_r = per_room(known)[room], per_room(pos)[room]  # [N, A]
        k_r[enc.room < 0], p_r[enc.room < 0] = 0.0, 0.0
        q_b = (p_b + self.alpha * prior) / (k_b + self.alpha)  # [N, A]
        out: np.ndarray = np.where(prior > 0, (p_r + self.beta * q_b) / (k_r + self.beta), 0.0)
        return out


def bias_check(r: Records, weights: np.ndarray, names: Sequence[str]) -> dict[str, Any]:
    """Per affordance: mean(y − p), its scene-bootstrap 95% interval, and whether that holds 0."""
    scenes = weights.shape[1]
    n = np.bincount(r.scene, minlength=scenes).astype(np.float64)  # [S]
    out: dict[str, Any] = {}
    for j, name in enumerate(names):
        sums = np.bincount(r.scene, weights=r.y[:, j] - r.p[:, j], minlength=scenes)  # [S]
        with np.errstate(invalid="ignore", divide="ignore"):
            lo, hi = interval((weights @ sums) / (weights @ n))
        mean = float(sums.sum() / n.sum()) if n.sum() else float("nan")
        out[name] = {"mean": mean, "low": lo, "high": hi, "holds": bool(lo <= 0.0 <= hi)}
    return out


def recalibration_slope(
    p: np.ndarray, y: np.ndarray, weights: np.ndarray, steps: int = 25
) -> np.ndarray:
    """float64 [B]: the slope b of logit P(y) = a + b·logit(p) under each row of item weights
    [B, n] (p, y float64 [n]), by Newton's method on all B fits at once."""
    z = logit(np.clip(p, EPS, 1.0 - EPS))  # [n]
    x = np.stack([np.ones_like(z), z], axis=1)  # [n, 2]
    theta = np.zeros((weights.shape[0], 2))
    theta[:, 1] = 1.0  # start at the identity map
    ridge = 1e-9 * np.eye(2)
    for _ in range(steps):
        q = expit(theta @ x.T)  # [B, n]
        grad = (weights * (y - q)) @ x  # [B, 2]
        h = np.einsum("bn,ni,nj->bij", weights * q * (1.0 - q), x, x) + ridge  # [B, 2, 2]
        theta = theta + np.linalg.solve(h, grad[..., None])[..., 0]
    return theta[:, 1]


def slope_check(r: Records, scene_weights: np.ndarray) -> dict[str, Any]:
    """The category's recalibration slope (all its affordances pooled), its scene-bootstrap 95%
    interval, and whether that holds 1."""
    k = r.p.shape[1]
    if r.p.shape[0] == 0:
        nan = float("nan")
        return {"slope": nan, "low": nan, "high": nan, "holds": False}
    p, y = r.p.ravel(), r.y.ravel()  # [n·k]
    scene = np.repeat(r.scene, k)
    point = float(recalibration_slope(p, y, np.ones((1, p.size)))[0])
    draws = recalibration_slope(p, y, scene_weights[:, scene])
    lo, hi = interval(draws)
    return {"slope": point, "low": lo, "high": hi, "holds": bool(lo <= 1.0 <= hi)}


def revealed_scores(
    estimators: Mapping[str, KnowingEstimator],
    tests: Sequence[EncodedGraph],
    taxonomy: Taxonomy,
    *,
    reference: str = "ceci",
    checked: Sequence[str] = ("ceci",),
    fractions: Sequence[float] = REVEALED,
    reveal_draws: int = REVEAL_DRAWS,
    draws: int = 1000,
    seed: int = 0,
) -> dict[str, Any]:
    """Scores of every estimator on the hidden objects at each share revealed, the differences to
    `reference` with scene-bootstrap intervals, and both calibration checks of `checked`."""
    weights = bootstrap_weights(len(tests), draws, seed)  # [draws, scenes]
    slope_weights = weights[:SLOPE_DRAWS]
    affordances = {c: list(cat.affordances) for c, cat in taxonomy.categories.items()}
    levels: dict[str, Any] = {}
    for f in fractions:
        records = hidden_records(estimators, tests, taxonomy, f, reveal_draws, seed)
        levels[f"{f:g}"] = {
            "revealed": f,
            "scores": {e: score_table(r) for e, r in records.items()},
            "differences": {
                e: differences(records[reference], r, weights)
                for e, r in records.items()
                if e != reference
            },
            "bias": {
                e: {c: bias_check(x, weights, affordances[c]) for c, x in records[e].items()}
                for e in checked
            },
            "slope": {
                e: {c: slope_check(x, slope_weights) for c, x in records[e].items()}
                for e in checked
            },
        }
    return {
        "fractions": list(fractions),
        "reveal_draws": reveal_draws,
        "bootstrap": {"draws": draws, "slope_draws": SLOPE_DRAWS, "seed": seed, "level": 0.95},
        "reference": reference,
        "levels": levels,
    }


def calibration_holds(revealed: Mapping[str, Any], level: str, name: str = "ceci") -> bool:
    """Whether both checks hold in every affordance and category at `level`."""
    entry = revealed["levels"][level]
    bias = all(a["holds"] for c in entry["bias"][name].values() for a in c.values())
    return bias and all(c["holds"] for c in entry["slope"][name].values())


def revealed_goals(revealed: Mapping[str, Any]) -> dict[str, Any]:
    """The goals on hidden objects, each with the figures it was judged on (`last`: the model
    shipped before)."""
    levels = revealed["levels"]

    def brier(level: str, name: str, cat: str = "mean") -> float:
        return float(levels[level]["scores"][name][cat]["brier"])

    goals: dict[str, Any] = {}
    if "last" in levels["0"]["scores"]:
        goals["no_worse_at_0"] = {
            "rule": "at 0% revealed: mean success Brier within 0.005 of the last shipped "
            "model's, chairs within 0.01",
            "ceci": {"mean": brier("0", "ceci"), "chair": brier("0", "ceci", "chair")},
            "reference": {"mean": brier("0", "last"), "chair": brier("0", "last", "chair")},
            "met": brier("0", "ceci") <= brier("0", "last") + 0.005
            and brier("0", "ceci", "chair") <= brier("0", "last", "chair") + 0.01,
        }
    for level, mean, chair in (("0.3", 0.37, 0.41), ("0.5", 0.35, None)):
        if level not in levels:
            continue
        got = {"mean": brier(level, "ceci")}
        met = got["mean"] <= mean
        rule = f"hidden objects at {float(level):.0%} revealed: mean success Brier <= {mean}"
        if chair is not None:
            got["chair"] = brier(level, "ceci", "chair")
            met = met and got["chair"] <= chair
            rule += f", chairs <= {chair}"
        goals[f"hidden_at_{level}"] = {"rule": rule, "ceci": got, "met": met}
    checked = [lv for lv in ("0", "0.3") if lv in levels]
    goals["calibration"] = {
        "rule": "per affordance the scene-bootstrap 95% interval of mean(y - p) holds 0, and per "
        "category that of the recalibration slope holds 1, at 0% and 30% revealed",
        "misses": {
            lv: [
                f"{c}/{a}: mean(y - p) {v['mean']:+.3f} [{v['low']:+.3f}, {v['high']:+.3f}]"
                for c, per in levels[lv]["bias"]["ceci"].items()
                for a, v in per.items()
                if not v["holds"]
            ]
            + [
                f"{c}: slope {v['slope']:.2f} [{v['low']:.2f}, {v['high']:.2f}]"
                for c, v in levels[lv]["slope"]["ceci"].items()
                if not v["holds"]
            ]
            for lv in checked
        },
        "met": all(calibration_holds(revealed, lv) for lv in checked),
    }
    return goals
