"""The optimal room visit order by Held–Karp dynamic programming over subsets.

With Q(S) = Π_{j∈S}(1 - P_j), which depends only on the set S, f(S ∪ {j}, j) = min_{i∈S}
f(S, i) + D[i, j]·Q(S) and f({j}, j) = d0_j; for E_found the DP uses Q(S) - S in place of Q(S).
O(2^n n^2) time, vectorized per subset size with numpy.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from planner.visit_order.problem import VisitProblem


def solve_exact(problem: VisitProblem, end_cost: np.ndarray | None = None) -> list[int]:
    """The optimal order by Held–Karp DP (exact; practical up to ~16 rooms). `end_cost` [n]:
    added, weighted by Q(all), for the room the order ends in."""
    n = problem.size
    if n == 0:
        return []
    end = np.zeros((1, n)) if end_cost is None else np.asarray(end_cost, dtype=np.float64)[None]
    orders = _held_karp(
        problem.success[None],
        problem.start_cost[None],
        problem.dist[None],
        end,
        np.asarray([problem.offset]),
    )  # [1, n]
    return [int(i) for i in orders[0]]


def _held_karp(
    success: np.ndarray,
    start: np.ndarray,
    dist: np.ndarray,
    end: np.ndarray,
    offset: np.ndarray | None = None,
) -> np.ndarray:
    """Optimal orders of B problems of n rooms at once: success, start, end [B, n], dist
    [B, n, n], offset [B] (default 0). With Q(S) = Π_{j∈S}(1 - P_j) - offset:
    f(S ∪ {j}, j) = min_{i∈S} f(S, i) + D[i, j]·Q(S), f({j}, j) = start_j·Q(∅); the answer is
    min_j f(all, j) + Q(all)·end_j. Returns [B, n]."""
    b, n = success.shape
    full = (1 << n) - 1
    members, layers = _subsets(n)
    # [B, 2^n]: Q(S) per problem
    survival = np.prod(np.where(members[None], 1.0 - success[:, None, :], 1.0), axis=2)
    off = np.zeros(b) if offset is None else offset  # [B]
    survival = np.maximum(survival - off[:, None], 0.0)
    f = np.full((b, 1 << n, n), np.inf)  # [B, 2^n, n]: f(S, last)
    parent = np.full((b, 1 << n, n), -1, dtype=np.int64)  # [B, 2^n, n]
    f[:, 1 << np.arange(n), np.arange(n)] = start * (1.0 - off[:, None])  # Q(∅) = 1 - offset
    for subsets, grow, room in layers:
        # cand[p, s, i, j] = f(S_s, i) + D[i, j] · Q(S_s)   [B, m, n, n]
        cand = f[:, subsets, :, None] + dist[:, None] * survival[:, subsets, None, None]
        arg = cand.argmin(axis=2)  # [B, m, n]
        best = np.take_along_axis(cand, arg[:, :, None, :], axis=2)[:, :, 0, :]  # [B, m, n]
        nxt = subsets[grow] | (1 << room)  # every (S, j ∉ S) pair
        f[:, nxt, room] = best[:, grow, room]
        parent[:, nxt, room] = arg[:, grow, room]
    last = np.argmin(f[:, full] + survival[:, full, None] * end, axis=1)  # [B]
    orders = np.empty((b, n), dtype=np.int64)  # [B, n]
    rows = np.arange(b)
    state = np.full(b, full, dtype=np.int64)
    for k in range(n - 1, -1, -1):
        orders[:, k] = last
        prev = parent[rows, state, last]
        state ^= 1 << last
        last = prev
    return orders


@lru_cache(maxsize=17)
def _subsets(n: int) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Membership [2^n, n] and, per subset size 1..n-1: the subsets [m] and their (index into
    them, room not in it) pairs, for the DP."""
    masks = np.arange(1 << n, dtype=np.int64)  # [2^n]
    members = ((masks[:, None] >> np.arange(n)) & 1).astype(bool)  # [2^n, n]
    popcount = members.sum(axis=1)  # [2^n]
    layers = []
    for k in range(1, n):
        subsets = masks[popcount == k]  # [m]
        grow, room = np.nonzero(~members[subsets])
        layers.append((subsets, grow, room))
    return members, layers
