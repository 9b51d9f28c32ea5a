"""Visit-order solvers: DP vs brute force, heuristic gap and moves, the objective itself."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from planner.visit_order.exact import solve_exact
from planner.visit_order.greedy import most_probable_first, nearest_first, ratio_first
from planner.visit_order.heuristic import HeuristicSettings, _Prefix, _Search, solve_heuristic
from planner.visit_order.problem import (
    Objective,
    VisitProblem,
    arrival_costs,
    expected_cost,
    expected_cost_if_found,
    order_cost,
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


def low_probability_problem(n: int, rng: np.random.Generator, p_max: float) -> VisitProblem:
    """Like `random_problem` but every room has P ~ U(0, p_max): close to a shortest path."""
    base = random_problem(n, rng)
    return VisitProblem(rng.uniform(0.0, p_max, n), base.start_cost, base.dist)


def brute_force_with_end(problem: VisitProblem, end_cost: np.ndarray) -> float:
    """Minimum of E(π) + Q(all)·end_cost[π_last] over every permutation."""
    best = np.inf
    for perm in itertools.permutations(range(problem.size)):
        order = list(perm)
        q_all = float(np.prod(1.0 - problem.success))
        best = min(best, expected_cost(order, problem) + q_all * end_cost[order[-1]])
    return best


@pytest.mark.parametrize("n", [1, 3, 6])
def test_exact_with_end_cost_matches_brute_force(n: int) -> None:
    rng = np.random.default_rng(40 + n)
    for _ in range(4):
        problem = random_problem(n, rng)
        end_cost = rng.uniform(0.0, 20.0, n)
        order = solve_exact(problem, end_cost)
        q_all = float(np.prod(1.0 - problem.success))
        got = expected_cost(order, problem) + q_all * end_cost[order[-1]]
        assert got == pytest.approx(brute_force_with_end(problem, end_cost), abs=1e-9)


@pytest.mark.parametrize("regime", ["typical", "low"])
def test_heuristic_within_two_percent_of_exact(regime: str) -> None:
    gaps = []
    for seed in range(150):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(9, 12))
        problem = (
            random_problem(n, rng)
            if regime == "typical"
            else (low_probability_problem(n, rng, 0.1))
        )
        exact = expected_cost(solve_exact(problem), problem)
        heur_order = solve_heuristic(problem)
        assert sorted(heur_order) == list(range(problem.size))
        gaps.append(expected_cost(heur_order, problem) / exact - 1.0)
    assert min(gaps) >= -1e-9  # the exact solver is never beaten
    assert max(gaps) <= 0.02


def as_moves(runs: np.ndarray, revs: np.ndarray) -> list[tuple[bool, int, int, int, int]]:
    """Candidate columns as (is_reversal, a, L, rev, g | b) tuples, runs first."""
    moves = [(False, int(a), int(n), int(r), int(g)) for a, n, r, g in runs.T]
    return moves + [(True, int(a), 0, 0, int(b)) for a, b in revs.T]


@pytest.mark.parametrize("objective", list(Objective))
@pytest.mark.parametrize(("n", "full"), [(12, True), (30, False), (60, False)])
def test_move_deltas_match_recomputed_costs(n: int, full: bool, objective: Objective) -> None:
    rng = np.random.default_rng(n)
    problem = random_problem(n, rng) if n != 30 else low_probability_problem(n, rng, 0.1)
    if objective is Objective.IF_FOUND:  # rarer successes: S well above FOUND_MIN
        problem = dataclasses.replace(problem, success=0.1 * problem.success)
    problem = dataclasses.replace(problem, objective=objective)
    search = _Search(problem, HeuristicSettings())
    assert (search.offset > 0) == (objective is Objective.IF_FOUND)
    seq = rng.permutation(n)
    movable = search.movable(seq)
    head = seq[: min(n, movable + 1)]
    state = _Prefix(head, search.q, search.dxz)
    flat = _Prefix(head, search.ones, search.dxz) if search.offset else None
    runs, revs = search._full(movable) if full else search._near(state, movable)
    max_len = movable - 1 if full else 3
    deltas = search.move_deltas(state, flat, runs, revs, max_len)
    moves = as_moves(runs, revs)
    assert len(moves) == len(deltas) > 0
    before = search.cost(head)
    for i in range(0, len(moves), max(1, len(moves) // 200)):
        one, lo, hi = search.move_delta(state, flat, moves[i])
        if not np.isfinite(deltas[i]):
            assert not np.isfinite(one)
            continue
        moved = head.copy()
        moved[lo:hi] = search._region(head, moves[i])
        assert sorted(moved.tolist()) == sorted(head.tolist())
        change = search.cost(moved) - before
        assert deltas[i] == pytest.approx(change, abs=1e-9 * state.cost)
        assert one == pytest.approx(change, abs=1e-9 * state.cost)


def test_prefix_rewrite_matches_rebuild() -> None:
    rng = np.random.default_rng(11)
    problem = low_probability_problem(40, rng, 0.2)
    search = _Search(problem, HeuristicSettings())
    state = _Prefix(rng.permutation(40), search.q, search.dxz)
    for _ in range(25):
        runs, revs = search._near(state, 40)
        moves = as_moves(runs, revs)
        move = moves[int(rng.integers(len(moves)))]
        delta, lo, hi = search._delta_one(state, move, search.q)
        if not np.isfinite(delta):
            continue
        before = state.cost
        state.rewrite(lo, hi, search._region(state.seq, move), search.q, search.dxz)
        fresh = _Prefix(state.seq, search.q, search.dxz)
        assert state.cost == pytest.approx(before + delta, rel=1e-9)
        for name in ("w", "e", "c", "ext", "pad", "pos"):
            np.testing.assert_allclose(getattr(state, name), getattr(fresh, name), rtol=1e-9)


@pytest.mark.parametrize("regime", ["typical", "low"])
def test_heuristic_on_large_instances_is_a_permutation_better_than_nearest(regime: str) -> None:
    rng = np.random.default_rng(5)
    problem = (
        random_problem(300, rng)
        if regime == "typical"
        else (low_probability_problem(300, rng, 0.01))
    )
    order = solve_heuristic(problem)
    assert sorted(order) == list(range(300))
    assert expected_cost(order, problem) < expected_cost(nearest_first(problem), problem)
    assert solve_heuristic(problem) == order  # deterministic


def test_heuristic_with_certain_rooms() -> None:
    rng = np.random.default_rng(9)
    base = random_problem(40, rng)
    success = base.success.copy()
    success[[3, 17]] = 1.0
    problem = VisitProblem(success, base.start_cost, base.dist)
    order = solve_heuristic(problem)
    assert sorted(order) == list(range(40))
    assert expected_cost(order, problem) <= expected_cost(ratio_first(problem), problem) + 1e-12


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


# ---------------------------------------------------------------- E_found (given a room succeeds)
def if_found(problem: VisitProblem) -> VisitProblem:
    return dataclasses.replace(problem, objective=Objective.IF_FOUND)


def cost_given_found_by_outcomes(order: list[int], problem: VisitProblem) -> float:
    """E[cost until the first success | some room succeeds], summed over all 2^n outcomes."""
    p = problem.success[order]
    leg = np.concatenate(([problem.start_cost[order[0]]], problem.dist[order[:-1], order[1:]]))
    total = mass = 0.0
    for outcome in itertools.product((0, 1), repeat=len(order)):
        if not any(outcome):
            continue
        chance = float(np.prod(np.where(outcome, p, 1.0 - p)))
        first = outcome.index(1)
        total += chance * float(leg[: first + 1].sum())
        mass += chance
    return total / mass


def brute_force_found(problem: VisitProblem) -> float:
    return min(
        float(expected_cost_if_found(list(o), problem) or 0.0)
        for o in itertools.permutations(range(problem.size))
    )


def test_cost_given_found_by_hand_and_by_outcomes() -> None:
    problem = VisitProblem(
        success=np.array([0.5, 0.25]),
        start_cost=np.array([2.0, 3.0]),
        dist=np.array([[0.0, 4.0], [4.0, 0.0]]),
    )
    # the second leg is walked when room 0 fails and room 1 succeeds: 0.5·0.25 of 1 - 0.5·0.75
    assert expected_cost_if_found([0, 1], problem) == pytest.approx(2.0 + 4.0 * 0.125 / 0.625)
    rng = np.random.default_rng(3)
    for n in (1, 3, 6):
        problem = random_problem(n, rng)
        order = rng.permutation(n).tolist()
        got = expected_cost_if_found(order, problem)
        assert got == pytest.approx(cost_given_found_by_outcomes(order, problem), rel=1e-9)


@pytest.mark.parametrize("n", range(1, 8))
def test_exact_and_heuristic_minimize_cost_given_found(n: int) -> None:
    rng = np.random.default_rng(200 + n)
    for k in range(6):
        problem = if_found(
            random_problem(n, rng) if k % 2 else low_probability_problem(n, rng, 0.05)
        )
        best = brute_force_found(problem)
        assert expected_cost_if_found(solve_exact(problem), problem) == pytest.approx(
            best, rel=1e-9, abs=1e-9
        )
        assert expected_cost_if_found(solve_heuristic(problem), problem) == pytest.approx(
            best, rel=1e-9, abs=1e-9
        )


def test_objectives_choose_different_orders_each_best_on_its_own() -> None:
    # a near room that rarely holds one, a far one that often does, on opposite sides: E prices
    # the walk back over the whole tour when neither does; given one does, the far room first
    problem = VisitProblem(
        success=np.array([0.2, 0.6]),
        start_cost=np.array([2.0, 6.0]),
        dist=np.array([[0.0, 8.0], [8.0, 0.0]]),
    )
    plain, found = solve_exact(problem), solve_exact(if_found(problem))
    assert plain == [0, 1] and found == [1, 0]
    assert expected_cost(plain, problem) < expected_cost(found, problem)
    assert expected_cost_if_found(found, problem) < expected_cost_if_found(plain, problem)  # type: ignore[operator]


def test_order_cost_reads_the_problems_objective() -> None:
    problem = random_problem(6, np.random.default_rng(8))
    order = [5, 0, 3, 1, 4, 2]
    assert order_cost(order, problem) == expected_cost(order, problem)
    found = if_found(problem)
    assert order_cost(order, found) == expected_cost_if_found(order, found)
    never = if_found(dataclasses.replace(problem, success=np.zeros(6)))
    assert order_cost(order, never) == expected_cost(order, never)  # E_found is undefined


def test_cost_given_found_with_no_possible_success_falls_back_to_expected() -> None:
    problem = if_found(
        VisitProblem(np.zeros(3), np.array([1.0, 2.0, 3.0]), np.ones((3, 3)) - np.eye(3))
    )
    assert problem.offset == 0.0
    assert expected_cost_if_found([0, 1, 2], problem) is None
    assert solve_exact(problem) == solve_exact(
        dataclasses.replace(problem, objective=Objective.EXPECTED)
    )


def test_cost_given_found_with_a_certain_room_is_the_expected_cost() -> None:
    rng = np.random.default_rng(9)
    base = random_problem(9, rng)
    success = base.success.copy()
    success[4] = 1.0
    problem = dataclasses.replace(base, success=success)
    order = solve_exact(if_found(problem))
    assert expected_cost_if_found(order, problem) == pytest.approx(expected_cost(order, problem))
    assert order == solve_exact(problem)


@pytest.mark.parametrize("regime", ["typical", "low"])
def test_heuristic_on_cost_given_found_near_exact_and_on_large_instances(regime: str) -> None:
    gaps = []
    for seed in range(60):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(9, 13))
        problem = if_found(
            random_problem(n, rng) if regime == "typical" else low_probability_problem(n, rng, 0.1)
        )
        exact = expected_cost_if_found(solve_exact(problem), problem)
        heur = expected_cost_if_found(solve_heuristic(problem), problem)
        assert exact is not None and heur is not None
        gaps.append(heur / exact - 1.0)
    assert min(gaps) >= -1e-9 and max(gaps) <= 0.02
    rng = np.random.default_rng(5)
    large = if_found(
        random_problem(300, rng) if regime == "typical" else low_probability_problem(300, rng, 0.01)
    )
    order = solve_heuristic(large)
    assert sorted(order) == list(range(300))
    got = expected_cost_if_found(order, large)
    unconditional = expected_cost_if_found(
        solve_heuristic(dataclasses.replace(large, objective=Objective.EXPECTED)), large
    )
    assert got is not None and unconditional is not None
    assert got <= unconditional * (1 + 1e-9)
    assert got < expected_cost_if_found(nearest_first(large), large)  # type: ignore[operator]
