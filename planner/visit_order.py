"""The room visit order that minimizes the expected travel cost until success.

Rooms i = 0..n-1 have success probabilities P_i (independent), a cost d0_i from the start and
a symmetric cost matrix D. For an order π the expected cost is

    E(π) = Σ_k d(π_{k-1}, π_k) · Π_{j<k} (1 - P_{π_j}),   π_{-1} = the start,

the k-th leg being paid only if every earlier room failed.

- `solve_exact`: Held–Karp dynamic programming over subsets. With Q(S) = Π_{j∈S}(1 - P_j),
  which depends only on the set S, f(S ∪ {j}, j) = min_{i∈S} f(S, i) + D[i, j]·Q(S) and
  f({j}, j) = d0_j. O(2^n n^2) time, vectorized per subset size with numpy.
- `solve_heuristic`: constructions (greedy on P/d, nearest first, most probable first; the best
  is kept) then local search on the true objective: or-opt (move a run of 1–6 rooms, 1–3 on
  large instances, either way round, anywhere) and 2-opt (reverse a run); when neither
  improves, an exact Held–Karp re-ordering of each run of 8 consecutive rooms (entry and exit
  fixed); repeated until nothing improves (optionally followed by seeded double-bridge kicks).
  Moves only consider the head of the order where Π(1-P) ≥ 1e-12 (plus a margin); the tail's
  weight is below that.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

# Survival factors (1 - P) are clamped to at least this inside the local search, so the
# ratios it takes stay finite when some P = 1; reported costs use the exact P.
_MIN_SURVIVAL = 1e-12
# Head of the order the local search works on: positions whose prior survival ≥ this.
_HEAD_SURVIVAL = 1e-12
_HEAD_MARGIN = 8
# Window search: re-order runs of this many rooms exactly; every start position up to this
# many movable rooms, every WINDOW/2-th beyond.
_WINDOW = 8
_WINDOW_FULL_STRIDE_UP_TO = 100
# or-opt moves runs of up to _LONG_RUN rooms while at most _LONG_RUN_UP_TO are movable, else 3.
_LONG_RUN = 6
_LONG_RUN_UP_TO = 50
# A move must improve the objective by more than this fraction of it.
_REL_TOL = 1e-12


class SolveMethod(StrEnum):
    EXACT = "exact"
    HEURISTIC = "heuristic"


@dataclass(frozen=True, slots=True)
class VisitProblem:
    """Room success probabilities [n], start costs [n] and room-to-room costs [n, n]."""

    success: np.ndarray  # float64 [n], in [0, 1]
    start_cost: np.ndarray  # float64 [n], finite, ≥ 0
    dist: np.ndarray  # float64 [n, n], finite, symmetric, zero diagonal

    @property
    def size(self) -> int:
        return int(self.success.shape[0])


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


def arrival_costs(order: list[int], problem: VisitProblem) -> list[float]:
    """Cumulative travel cost on arriving at each room of the order."""
    return [float(x) for x in np.cumsum(legs(order, problem))]


def solve_exact(problem: VisitProblem, end_cost: np.ndarray | None = None) -> list[int]:
    """The optimal order by Held–Karp DP (exact; practical up to ~16 rooms).

    `end_cost` [n], if given, is added for the room the order ends in, weighted by Q(all):
    the cost of going on to a fixed next node (used by the heuristic's window search).
    """
    n = problem.size
    if n == 0:
        return []
    full = (1 << n) - 1
    masks = np.arange(1 << n, dtype=np.int64)  # [2^n]
    survival = np.ones(1 << n)  # [2^n]: Q(S)
    members = ((masks[:, None] >> np.arange(n)) & 1).astype(bool)  # [2^n, n]
    for i in range(n):
        survival[members[:, i]] *= 1.0 - problem.success[i]
    f = np.full((1 << n, n), np.inf)  # [2^n, n]: f(S, last)
    parent = np.full((1 << n, n), -1, dtype=np.int64)  # [2^n, n]
    singles = 1 << np.arange(n)
    f[singles, np.arange(n)] = problem.start_cost
    popcount = members.sum(axis=1)  # [2^n]
    for k in range(1, n):
        subsets = masks[popcount == k]  # [m]
        # cand[s, i, j] = f(S_s, i) + D[i, j] · Q(S_s)
        cand = f[subsets][:, :, None] + problem.dist[None, :, :] * survival[subsets][:, None, None]
        best = cand.min(axis=1)  # [m, n]
        arg = cand.argmin(axis=1)  # [m, n]
        for j in range(n):
            open_ = ~members[subsets, j]
            nxt = subsets[open_] | (1 << j)
            f[nxt, j] = best[open_, j]
            parent[nxt, j] = arg[open_, j]
    final = f[full] if end_cost is None else f[full] + survival[full] * end_cost
    last = int(np.argmin(final))
    order = [last]
    s = full
    while True:
        prev = int(parent[s, last])
        if prev < 0:
            break
        s ^= 1 << last
        last = prev
        order.append(last)
    order.reverse()
    return order


# ----------------------------------------------------------------------- naive orders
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


def _greedy(problem: VisitProblem, key: object) -> list[int]:
    n = problem.size
    left = np.ones(n, dtype=bool)
    order: list[int] = []
    d = problem.start_cost.copy()
    for _ in range(n):
        score = np.where(left, key(problem.success, d), -np.inf)  # type: ignore[operator]
        j = int(np.argmax(score))
        order.append(j)
        left[j] = False
        d = problem.dist[j]
    return order


# ----------------------------------------------------------------------- heuristic
def solve_heuristic(problem: VisitProblem, max_rounds: int = 100, kicks: int = 0) -> list[int]:
    """Best construction, then local search with kicks on the expected cost (see module doc).

    `kicks` (default 0) double-bridge perturbations of the best order found, each followed by
    local search and kept if better; seeded, so deterministic. Slower; rarely needed.
    """
    n = problem.size
    if n <= 1:
        return list(range(n))
    starts = [ratio_first(problem), nearest_first(problem), most_probable_first(problem)]
    if n > 50:  # keep only the best construction on large instances
        starts = [min(starts, key=lambda o: expected_cost(o, problem))]
    best: list[int] = []
    best_cost = np.inf
    for order in starts:
        order = _local_search(order, problem, max_rounds)
        cost = expected_cost(order, problem)
        if cost < best_cost:
            best, best_cost = order, cost
    rng = np.random.default_rng(n)
    for _ in range(kicks if n >= 4 else 0):
        i, j, k = sorted(rng.choice(np.arange(1, n), size=3, replace=False).tolist())
        kicked = best[:i] + best[j:k] + best[i:j] + best[k:]  # double bridge: A C B D
        order = _local_search(kicked, problem, max_rounds)
        cost = expected_cost(order, problem)
        if cost < best_cost - _REL_TOL * abs(best_cost):
            best, best_cost = order, cost
    return best


class _Search:
    """Local search state on (a prefix of) an order, ending in an optional fixed sink."""

    def __init__(self, problem: VisitProblem, q: np.ndarray):
        self.p = problem
        self.q = q  # [n] clamped survival factors

    def cost(self, seq: np.ndarray) -> float:
        if len(seq) == 0:
            return 0.0
        lg = np.empty(len(seq))
        lg[0] = self.p.start_cost[seq[0]]
        lg[1:] = self.p.dist[seq[:-1], seq[1:]]
        pre = np.concatenate(([1.0], np.cumprod(self.q[seq])[:-1]))
        return float(np.dot(lg, pre))

    def or_opt(self, seq: np.ndarray, movable: int, cur: float) -> tuple[np.ndarray, float, bool]:
        """Move runs of 1–3 rooms (within the first `movable`) to their best place."""
        improved = False
        dist, d0, q = self.p.dist, self.p.start_cost, self.q
        for length in range(1, (_LONG_RUN if movable <= _LONG_RUN_UP_TO else 3) + 1):
            a = 0
            while a + length <= movable:
                seg = seq[a : a + length]
                rest = np.concatenate((seq[:a], seq[a + length :]))  # [m]
                m = len(rest)
                if m == 0:  # the run is the whole order: nowhere else to put it
                    break
                last_ok = m if movable == len(seq) else m - (len(seq) - movable)
                pre = np.concatenate(([1.0], np.cumprod(q[rest])))  # [m+1]
                lg = np.empty(m)
                lg[0] = d0[rest[0]]
                lg[1:] = dist[rest[:-1], rest[1:]]
                w = lg * pre[:m]  # [m]: each leg's weighted cost
                base = float(w.sum())
                after = np.concatenate((np.cumsum(w[::-1])[::-1][1:], [0.0]))  # [m]: Σ_{k>b} w_k
                best_val, best_b, best_seg = np.inf, -1, seg
                for s in (seg, seg[::-1]) if length > 1 else (seg,):
                    f = float(np.prod(q[s]))
                    inner = 0.0
                    run = 1.0
                    for t in range(length - 1):
                        run *= q[s[t]]
                        inner += dist[s[t], s[t + 1]] * run
                    b = np.arange(last_ok + 1)  # insert before rest[b]
                    enter = np.where(b == 0, d0[s[0]], dist[rest[np.maximum(b - 1, 0)], s[0]])
                    val = base + pre[b] * (enter + inner)
                    inside = b < m
                    bi = b[inside]
                    val[inside] += (
                        -w[bi] + pre[bi] * f * dist[s[-1], rest[bi]] + (f - 1.0) * after[bi]
                    )
                    j = int(np.argmin(val))
                    if val[j] < best_val:
                        best_val, best_b, best_seg = float(val[j]), j, s
                if best_val < cur - _REL_TOL * abs(cur):
                    seq = np.concatenate((rest[:best_b], best_seg, rest[best_b:]))
                    cur = best_val
                    improved = True
                a += 1
        return seq, cur, improved

    def two_opt(self, seq: np.ndarray, movable: int, cur: float) -> tuple[np.ndarray, float, bool]:
        """Reverse runs seq[a..b] (b < movable) where that lowers the cost."""
        improved = False
        dist, d0, q = self.p.dist, self.p.start_cost, self.q
        n = len(seq)
        for a in range(movable - 1):
            qa = np.cumprod(q[seq])  # [n]: survival after position k
            qpre_a = 1.0 if a == 0 else qa[a - 1]
            e = dist[seq[:-1], seq[1:]]  # [n-1]: edge k → k+1
            b = np.arange(a + 1, movable)  # [r]
            left_cost = d0 if a == 0 else dist[seq[a - 1]]
            delta = qpre_a * (left_cost[seq[b]] - left_cost[seq[a]])
            has_next = b + 1 < n
            bn = b[has_next]
            delta[has_next] += qa[bn] * (dist[seq[a], seq[bn + 1]] - dist[seq[bn], seq[bn + 1]])
            ek = e[a : movable - 1]  # edges a..movable-2
            qk = qa[a : movable - 1]
            rev = np.cumsum(ek / qk)  # Σ_{k=a}^{b-1} e_k / Q_k, for b = a+1..
            fwd = np.cumsum(ek * qk)
            delta += qpre_a * qa[b] * rev - fwd
            j = int(np.argmin(delta))
            if delta[j] < -_REL_TOL * abs(cur):
                bj = int(b[j])
                seq = np.concatenate((seq[:a], seq[a : bj + 1][::-1], seq[bj + 1 :]))
                cur = self.cost(seq)
                improved = True
        return seq, cur, improved

    def windows(
        self, seq: np.ndarray, movable: int, cur: float, width: int, stride: int
    ) -> tuple[np.ndarray, float, bool]:
        """Re-order each run of `width` rooms (within the first `movable`) exactly."""
        improved = False
        dist, d0, q = self.p.dist, self.p.start_cost, self.q
        for i in range(0, max(movable - width, 0) + 1, stride):
            win = seq[i : i + width]
            entry = d0 if i == 0 else dist[seq[i - 1]]
            nxt = seq[i + width] if i + width < len(seq) else None
            sub = VisitProblem(1.0 - q[win], entry[win], dist[np.ix_(win, win)])
            end = dist[win, nxt] if nxt is not None else None
            new = win[solve_exact(sub, end)]
            if np.array_equal(new, win):
                continue
            cand = np.concatenate((seq[:i], new, seq[i + width :]))
            cost = self.cost(cand)
            if cost < cur - _REL_TOL * abs(cur):
                seq, cur, improved = cand, cost, True
        return seq, cur, improved


def _local_search(order: list[int], problem: VisitProblem, max_rounds: int) -> list[int]:
    q = np.maximum(1.0 - problem.success, _MIN_SURVIVAL)
    search = _Search(problem, q)
    full = np.asarray(order, dtype=np.int64)
    n = len(full)
    for _ in range(max_rounds):
        prior = np.concatenate(([1.0], np.cumprod(q[full])[:-1]))  # [n]
        head = int(np.searchsorted(-prior, -_HEAD_SURVIVAL, side="right"))
        movable = min(n, max(head, 1) + _HEAD_MARGIN)
        seq_len = min(n, movable + 1)  # one fixed sink after the movable part, if any
        seq, tail = full[:seq_len], full[seq_len:]
        cur = search.cost(seq)
        seq, cur, a = search.or_opt(seq, movable, cur)
        seq, cur, b = search.two_opt(seq, movable, cur)
        c = False
        if not (a or b):  # exact re-ordering of short runs, once the cheap moves are stuck
            stride = 1 if movable <= _WINDOW_FULL_STRIDE_UP_TO else _WINDOW // 2
            seq, cur, c = search.windows(seq, movable, cur, min(_WINDOW, movable), stride)
        full = np.concatenate((seq, tail))
        if not (a or b or c):
            break
    return [int(i) for i in full]
