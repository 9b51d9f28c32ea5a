"""Visit-order solvers: DP vs brute force, heuristic gap, the objective itself."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.visit_order import (
    VisitProblem,
    arrival_costs,
    expected_cost,
    most_probable_first,
    nearest_first,
    solve_exact,
    solve_heuristic,
)


def random_problem(n: int, rng: np.random.Generator) -> VisitProblem:
    """Rooms at random points in a 20 m square, 1–3 objects each with p ~ U(0, 1)."""
    pts = rng.uniform(0.0, 20.0, (n, 2))
    start = rng.uniform(0.0, 20.0, 2)
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    start_cost = np.linalg.norm(pts - start, axis=1)
    k = rng.integers(1, 4, n)
    p = rng.uniform(0.0, 1.0, (n, 3)) * (np.arange(3)[None] < k[:, None])
    return VisitProblem(1.0 - np.prod(1.0 - p, axis=1), start_cost, dist)


def brute_force(problem: VisitProblem) -> float:
    """Minimum expected cost over every permutation, evaluated all at once."""
    perms = np.array(list(itertools.permutations(range(problem.size))))  # [n!, n]
    legs = np.concatenate(
        (problem.start_cost[perms[:, :1]], problem.dist[perms[:, :-1], perms[:, 1:]]), axis=1
    )  # [n!, n]
    survival = np.cumprod(1.0 - problem.success[perms], axis=1)  # [n!, n]
    weights = np.concatenate((np.ones((len(perms), 1)), survival[:, :-1]), axis=1)
    return float((legs * weights).sum(axis=1).min())


def test_expected_cost_by_hand() -> None:
    problem = VisitProblem(
        success=np.array([0.5, 0.25]),
        start_cost=np.array([2.0, 3.0]),
        dist=np.array([[0.0, 4.0], [4.0, 0.0]]),
    )
    assert expected_cost([0, 1], problem) == pytest.approx(2.0 + 4.0 * 0.5)
    assert expected_cost([1, 0], problem) == pytest.approx(3.0 + 4.0 * 0.75)
    assert arrival_costs([1, 0], problem) == [3.0, 7.0]
    assert solve_exact(problem) == [0, 1]


@pytest.mark.parametrize("n", range(1, 9))
def test_exact_matches_brute_force(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(6):
        problem = random_problem(n, rng)
        order = solve_exact(problem)
        assert sorted(order) == list(range(n))
        assert expected_cost(order, problem) == pytest.approx(brute_force(problem), abs=1e-9)


def test_exact_with_certain_room_and_zero_cost_start() -> None:
    problem = VisitProblem(
        success=np.array([0.1, 1.0, 0.6]),
        start_cost=np.array([0.0, 5.0, 1.0]),
        dist=np.array([[0.0, 5.0, 1.0], [5.0, 0.0, 4.0], [1.0, 4.0, 0.0]]),
    )
    assert expected_cost(solve_exact(problem), problem) == pytest.approx(brute_force(problem))


def test_heuristic_within_two_percent_of_exact() -> None:
    gaps = []
    for seed in range(100):
        rng = np.random.default_rng(seed)
        problem = random_problem(int(rng.integers(9, 13)), rng)
        exact = expected_cost(solve_exact(problem), problem)
        heur_order = solve_heuristic(problem)
        assert sorted(heur_order) == list(range(problem.size))
        gaps.append(expected_cost(heur_order, problem) / exact - 1.0)
    assert min(gaps) >= -1e-9  # the exact solver is never beaten
    assert max(gaps) <= 0.02


def test_heuristic_improves_on_naive_orders() -> None:
    rng = np.random.default_rng(7)
    problem = random_problem(60, rng)
    heur = expected_cost(solve_heuristic(problem), problem)
    assert heur <= expected_cost(nearest_first(problem), problem)
    assert heur <= expected_cost(most_probable_first(problem), problem)


def test_naive_orders() -> None:
    problem = VisitProblem(
        success=np.array([0.2, 0.9, 0.5]),
        start_cost=np.array([1.0, 3.0, 2.0]),
        dist=np.array([[0.0, 4.0, 1.5], [4.0, 0.0, 3.0], [1.5, 3.0, 0.0]]),
    )
    assert nearest_first(problem) == [0, 2, 1]
    assert most_probable_first(problem) == [1, 2, 0]


def test_empty_and_single() -> None:
    empty = VisitProblem(np.zeros(0), np.zeros(0), np.zeros((0, 0)))
    assert solve_exact(empty) == [] and solve_heuristic(empty) == []
    one = VisitProblem(np.array([0.3]), np.array([2.0]), np.zeros((1, 1)))
    assert solve_exact(one) == [0] and solve_heuristic(one) == [0]
    assert expected_cost([0], one) == 2.0


def test_kicks_never_worsen_the_heuristic() -> None:
    rng = np.random.default_rng(3)
    problem = random_problem(14, rng)
    plain = expected_cost(solve_heuristic(problem), problem)
    kicked = solve_heuristic(problem, kicks=5)
    assert sorted(kicked) == list(range(14))
    assert expected_cost(kicked, problem) <= plain + 1e-12
