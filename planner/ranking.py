"""Target score and ranking: score = p / (1 + cost_weight · c), then lower cost, then node id.

Scores and costs equal to 12 significant digits count as tied.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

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
        return asdict(self)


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
