"""The room visit problem and its objectives: the expected travel cost (until success).

For rooms with independent success probabilities P, start costs d0 and symmetric costs D:

    E(π) = Σ_k d(π_{k-1}, π_k) · Π_{j<k} (1 - P_{π_j}),   π_{-1} = the start,
    E_found(π) = Σ_k d(π_{k-1}, π_k) · (Π_{j<k}(1 - P_{π_j}) - S) / (1 - S),   S = Π_all (1 - P_j).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

FOUND_MIN = 1e-9


class SolveMethod(StrEnum):
    EXACT = "exact"
    HEURISTIC = "heuristic"


class Objective(StrEnum):
    """What the room order minimizes."""

    IF_FOUND = "if_found"  # E_found: the expected cost until success, given a room succeeds
    EXPECTED = "expected"  # E: also the whole tour, paid when no room succeeds


@dataclass(frozen=True, slots=True)
class VisitProblem:
    """Room success probabilities [n], start costs [n] and room-to-room costs [n, n], and
    the objective it is solved for (E by default)."""

    success: np.ndarray  # float64 [n], in [0, 1]
    start_cost: np.ndarray  # float64 [n], finite, ≥ 0
    dist: np.ndarray  # float64 [n, n], finite, symmetric, zero diagonal
    objective: Objective = Objective.EXPECTED

    def __post_init__(self) -> None:
        n = self.success.shape[0] if self.success.ndim == 1 else -1
        if self.start_cost.shape != (n,) or self.dist.shape != (n, n):
            raise ValueError(
                f"VisitProblem shapes disagree: success {self.success.shape}, start_cost "
                f"{self.start_cost.shape}, dist {self.dist.shape}"
            )
        if not np.all((self.success >= 0.0) & (self.success <= 1.0)):
            raise ValueError("VisitProblem success probabilities must lie in [0, 1]")
        for name, costs in (("start_cost", self.start_cost), ("dist", self.dist)):
            if not np.all(np.isfinite(costs) & (costs >= 0.0)):
                raise ValueError(f"VisitProblem {name} must be finite and >= 0")

    @property
    def size(self) -> int:
        return int(self.success.shape[0])

    @property
    def none_found(self) -> float:
        """S = Π(1 - P_j) over every room: the chance that no room succeeds."""
        return float(np.prod(1.0 - self.success))

    @property
    def offset(self) -> float:
        """S for E_found (what it takes off each leg's weight); 0 for E, or where 1 - S or S is
        below FOUND_MIN."""
        s = self.none_found
        found = self.objective is Objective.IF_FOUND
        return s if found and FOUND_MIN <= s <= 1.0 - FOUND_MIN else 0.0


def legs(order: list[int], problem: VisitProblem) -> np.ndarray:
    """The travel cost of each leg of the order [n]: start → π_0, π_0 → π_1, ..."""
    if not order:
        return np.zeros(0)
    idx = np.asarray(order, dtype=np.int64)
    out = np.empty(len(order))  # [n]
    out[0] = problem.start_cost[idx[0]]
    out[1:] = problem.dist[idx[:-1], idx[1:]]
    return out


def expected_cost(order: list[int], problem: VisitProblem) -> float:
    """E(π) for a permutation of the rooms (or a prefix of one)."""
    if not order:
        return 0.0
    survival = np.cumprod(1.0 - problem.success[np.asarray(order, dtype=np.int64)])  # [n]
    weights = np.concatenate(([1.0], survival[:-1]))  # [n]: Π_{j<k}(1 - P_{π_j})
    return float(np.dot(legs(order, problem), weights))


def expected_cost_if_found(order: list[int], problem: VisitProblem) -> float | None:
    """E_found(π) for a permutation of the rooms: the expected cost until success, given that
    a room succeeds (None where 1 - S < FOUND_MIN)."""
    s = problem.none_found
    if 1.0 - s < FOUND_MIN:
        return None
    if not order:
        return 0.0
    p = problem.success[np.asarray(order, dtype=np.int64)]  # [n]
    # the chance that a room at position ≥ k succeeds: 1 - Π_{j≥k}(1 - P_j), without the
    # cancellation of W_k - S where every P is small
    with np.errstate(divide="ignore"):  # log(0) where P = 1: every later room is certain
        later = -np.expm1(np.cumsum(np.log1p(-p)[::-1])[::-1])  # [n]
    weights = np.concatenate(([1.0], np.cumprod(1.0 - p)[:-1])) * later / (1.0 - s)  # [n]
    return float(np.dot(legs(order, problem), weights))


def order_cost(order: list[int], problem: VisitProblem) -> float:
    """The cost of an order as the problem's objective reads it: E_found for
    `Objective.IF_FOUND` (E where no room can succeed), else E."""
    if problem.objective is Objective.IF_FOUND:
        found = expected_cost_if_found(order, problem)
        if found is not None:
            return found
    return expected_cost(order, problem)


def objective(order: list[int], problem: VisitProblem) -> float:
    """The quantity the solvers minimize, up to the constant factor 1 / (1 - S): E(π) - S·L(π),
    S = `problem.offset` (0 for E)."""
    return expected_cost(order, problem) - problem.offset * float(legs(order, problem).sum())


def arrival_costs(order: list[int], problem: VisitProblem) -> list[float]:
    """Cumulative travel cost on arriving at each room of the order."""
    return [float(x) for x in np.cumsum(legs(order, problem))]
