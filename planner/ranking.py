"""Target score and ranking.

    score = p / (1 + cost_weight · c)

p is the probability of the task's affordance and c the travel cost from the start (metres,
or hops under the hop-count fallback). `cost_weight` is per cost unit: at the default 0.1 an
object 10 m away scores half its probability; 0 ranks by probability alone.

Ranking is by score (higher first), then travel cost (lower first), then node id (Unicode
code-point order), so that the input order never decides. Scores and costs equal to 12
significant digits count as tied: sums of the same distances taken along different paths differ
in their last bits.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_COST_WEIGHT = 0.1


def score(probability: float, cost: float, cost_weight: float) -> float:
    """p / (1 + w·c): in [0, p], decreasing in the cost."""
    return probability / (1.0 + cost_weight * cost)


@dataclass(frozen=True, slots=True)
class Target:
    """One ranked target object."""

    id: str
    room: str
    probability: float
    travel_cost: float
    score: float

    def to_dict(self) -> dict[str, object]:
        return {
            "id": self.id,
            "room": self.room,
            "probability": self.probability,
            "travel_cost": self.travel_cost,
            "score": self.score,
        }


def rank_targets(
    reachable: list[tuple[str, str, float, float]],
    cost_weight: float,
    max_targets: int,
    min_probability: float,
) -> list[Target]:
    """(id, room, p, c) → the best `max_targets` with p ≥ min_probability, best first."""
    targets = [
        Target(i, room, p, c, score(p, c, cost_weight))
        for i, room, p, c in reachable
        if p >= min_probability
    ]
    targets.sort(key=lambda t: (-tie_key(t.score), tie_key(t.travel_cost), t.id))
    return targets[:max_targets]


def tie_key(value: float) -> float:
    """`value` to 12 significant digits: values that differ only in rounding compare equal."""
    return float(f"{value:.12g}")
