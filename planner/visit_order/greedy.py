"""Greedy room visit orders: nearest first, most probable first, highest P / d first."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.visit_order.problem import VisitProblem


def nearest_first(problem: VisitProblem) -> list[int]:
    """Greedy: always go to the nearest unvisited room."""
    return _greedy(problem, lambda p, d: -d)


def most_probable_first(problem: VisitProblem) -> list[int]:
    """Rooms by decreasing success probability (ties: nearer to the start first)."""
    n = problem.size
    return sorted(range(n), key=lambda i: (-problem.success[i], problem.start_cost[i], i))


def ratio_first(problem: VisitProblem) -> list[int]:
    """Greedy: always go to the room with the highest P / d from where the robot is."""

    def key(p: np.ndarray, d: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(d > 0, p / np.where(d > 0, d, 1.0), np.inf)
        return np.where(np.isinf(r), 1e300 + p, r)

    return _greedy(problem, key)


def _greedy(
    problem: VisitProblem, key: Callable[[np.ndarray, np.ndarray], np.ndarray]
) -> list[int]:
    """Always go to the unvisited room of highest key(P [n], cost from here [n, n])."""
    n = problem.size
    if n == 0:
        return []
    # [n+1, n]: row i = the key of each room from room i, row n = from the start
    scores = key(problem.success[None, :], np.vstack((problem.dist, problem.start_cost[None])))
    visited = np.zeros(n)  # [n]: -inf once visited
    order: list[int] = []
    here = n
    for _ in range(n):
        j = int(np.argmax(scores[here] + visited))
        order.append(j)
        visited[j] = -np.inf
        here = j
    return order
