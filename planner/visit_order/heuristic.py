"""Room visit orders by local search on the problem's objective.

`solve_heuristic`: greedy and seeded random constructions, each improved by or-opt and 2-opt
moves priced in O(1) from prefix arrays W_k = Π_{j<k}(1 - P_{π_j}), C_k = Σ_{j<k} d_j W_j and
U_k = Σ_{j<k} d_j / W_j; beyond 24 rooms only moves towards a room's 8 nearest, plus exact
re-ordering of windows of 8 while ≤ 40 rooms are movable. The best order found is kept.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from planner.limits import WorkBudget
from planner.visit_order.exact import _held_karp
from planner.visit_order.greedy import most_probable_first, nearest_first, ratio_first
from planner.visit_order.problem import VisitProblem, objective

# Survival factors (1 - P) are clamped to at least this inside the local search, so the
# ratios it takes stay finite when some P = 1; reported costs use the exact P.
_MIN_SURVIVAL = 1e-12
# Head of the order the local search works on: positions whose prior survival ≥ this.
_HEAD_SURVIVAL = 1e-12
_HEAD_MARGIN = 8
# A move must improve the objective by more than this fraction of it.
_REL_TOL = 1e-10
# Forward moves of a run whose survival is below this are skipped (their delta divides by it).
_MIN_FORWARD_SURVIVAL = 1e-3


@dataclass(frozen=True, slots=True)
class HeuristicSettings:
    """Tuning of `solve_heuristic` (the defaults meet its speed and gap targets)."""

    neighbours: int = 8  # near rooms tried per room beyond `full_up_to` movable rooms
    full_up_to: int = 24  # up to this many movable rooms every move is tried (runs of any length)
    run_length: int = 3  # longest run that or-opt moves on larger instances
    window: int = 8  # width of the exact Held–Karp window re-ordering...
    window_up_to: int = 40  # ...used while at most this many rooms are movable
    small_up_to: int = 24  # up to this many rooms: `restarts` extra random starts
    restarts: int = 4
    tries: int = 1024  # improving candidates re-checked and applied per sweep, at most
    min_gain: float = 1e-3  # beyond `full_up_to` movable: stop once a sweep gains less


_DEFAULT_SETTINGS = HeuristicSettings()


def solve_heuristic(
    problem: VisitProblem,
    max_rounds: int = 100,
    kicks: int = 0,
    settings: HeuristicSettings = _DEFAULT_SETTINGS,
    budget: WorkBudget | None = None,
) -> list[int]:
    """Best of several constructions after local search, then seeded kicks (see module doc)."""
    n = problem.size
    if n <= 1:
        return list(range(n))
    search = _Search(problem, settings, budget)
    starts = [ratio_first(problem), nearest_first(problem), most_probable_first(problem)]
    rng = np.random.default_rng(n)
    if n <= settings.small_up_to:  # small: local search is cheap, so start from more places
        starts += [rng.permutation(n).tolist() for _ in range(settings.restarts)]
    elif n > 50:  # keep only the best construction on large instances
        starts = [min(starts, key=lambda o: objective(o, problem))]
    best = np.asarray(starts[0], dtype=np.int64)
    best_cost = np.inf
    for order in starts:
        seq, cost = search.descend(np.asarray(order, dtype=np.int64), max_rounds)
        if cost < best_cost:
            best, best_cost = seq, cost
    for _ in range(kicks if n >= 4 else 0):
        head = search.movable(best)
        if head < 4:
            break
        i, j, k = sorted(rng.choice(np.arange(1, head), size=3, replace=False).tolist())
        kicked = np.concatenate((best[:i], best[j:k], best[i:j], best[k:]))  # A C B D
        seq, cost = search.descend(kicked, max_rounds)
        if cost < best_cost - _REL_TOL * abs(best_cost):
            best, best_cost = seq, cost
    return [int(i) for i in best]


class _Prefix:
    """Prefix arrays of an order for O(1) move deltas. Position k holds room seq[k]."""

    def __init__(self, seq: np.ndarray, q: np.ndarray, dxz: np.ndarray):
        n = dxz.shape[0] - 1  # index n: the start (as a predecessor) / nothing (as a successor)
        m = len(seq)
        self.seq = seq.copy()  # [m]
        self.ext = np.concatenate(([n], seq))  # [m+1]: ext[k] = room before position k
        self.pad = np.concatenate((seq, [n]))  # [m+1]: pad[k] = room at k, n past the end
        w = np.empty(m + 1)  # [m+1]: W[k] = Π_{j<k} q(seq[j]), the weight of leg k
        w[0] = 1.0
        np.cumprod(q[seq], out=w[1:])
        self.w = w
        e = np.zeros(m + 1)  # [m+1]: leg into position k, 0 past the end
        e[:m] = dxz[self.ext[:-1], seq]
        self.e = e
        c = np.zeros(m + 1)  # [m+1]: C[k] = Σ_{j<k} e_j W_j
        np.cumsum(e[:m] * w[:m], out=c[1:])
        self.c = c
        u = np.zeros(m + 1)  # [m+1]: U[k] = Σ_{1≤j<k} e_j / W_j (for reversals)
        np.cumsum(e[1:m] / w[1:m], out=u[2:])
        self.u = u
        self.cost = float(c[m])
        pos = np.full(n + 1, 2 * m + 4, dtype=np.int64)  # [n+1]: position of each room, or far
        pos[seq] = np.arange(m)
        self.pos = pos

    def rewrite(self, lo: int, hi: int, region: np.ndarray, q: np.ndarray, dxz: np.ndarray) -> None:
        """Put `region` (a permutation of seq[lo:hi]) at lo..hi-1: recompute the arrays there
        and shift C and U after it (their later terms do not change)."""
        m = len(self.seq)
        seq, w, e, c, u = self.seq, self.w, self.e, self.c, self.u
        seq[lo:hi] = region
        self.ext[lo + 1 : hi + 1] = region
        self.pad[lo:hi] = region
        self.pos[region] = np.arange(lo, hi)
        w[lo + 1 : hi + 1] = w[lo] * np.cumprod(q[region])
        top = min(hi + 1, m)  # legs into lo..top-1 change
        e[lo:top] = dxz[self.ext[lo:top], seq[lo:top]]
        before = c[top]
        c[lo + 1 : top + 1] = c[lo] + np.cumsum(e[lo:top] * w[lo:top])
        c[top + 1 :] += c[top] - before
        s0 = max(lo, 1)
        before = u[top]
        if top > s0:
            u[s0 + 1 : top + 1] = u[s0] + np.cumsum(e[s0:top] / w[s0:top])
        u[top + 1 :] += u[top] - before
        self.cost = float(c[m])


class _Search:
    """Or-opt and 2-opt on the expected cost with prefix-sum deltas, plus window DP."""

    def __init__(
        self,
        problem: VisitProblem,
        settings: HeuristicSettings,
        budget: WorkBudget | None = None,
    ):
        n = problem.size
        self.p = problem
        self.s = settings
        self.budget = budget
        self.q = np.maximum(1.0 - problem.success, _MIN_SURVIVAL)  # [n] clamped survival
        self.offset = problem.offset  # S for E_found, 0 for E
        self.ones = np.ones(n)  # [n]: the survival of the twin that prices L (every P = 0)
        dxz = np.zeros((n + 1, n + 1))  # [n+1, n+1]: row n = from the start, column n = to nothing
        dxz[:n, :n] = problem.dist
        dxz[n, :n] = problem.start_cost
        self.dxz = dxz
        k = min(settings.neighbours, n - 1)
        self.near: np.ndarray | None = None  # [n+1, k]: nearest rooms to each room, the start
        if 0 < k < n - 1:
            masked = problem.dist + np.diag(np.full(n, np.inf))  # [n, n]
            near = np.argpartition(masked, k - 1, axis=1)[:, :k]
            self.near = np.vstack((near, np.argsort(problem.start_cost)[:k][None]))
        self._full_moves: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def movable(self, seq: np.ndarray) -> int:
        """How many leading rooms the search may move: prior survival ≥ threshold, + margin."""
        prior = np.cumprod(self.q[seq])  # [n]: survival after each position
        head = 1 + int(np.searchsorted(-prior, -_HEAD_SURVIVAL, side="right"))
        return min(len(seq), head + _HEAD_MARGIN)

    def cost(self, seq: np.ndarray) -> float:
        """The objective of the order (or head) `seq`: E less offset times its length."""
        cost = _Prefix(seq, self.q, self.dxz).cost
        return cost - self.offset * _Prefix(seq, self.ones, self.dxz).cost if self.offset else cost

    def descend(self, full: np.ndarray, max_rounds: int) -> tuple[np.ndarray, float]:
        """Local search to a local optimum of the moves and (small heads) the windows."""
        n = len(full)
        use_windows = True
        for _ in range(max_rounds):
            if self.budget is not None:
                self.budget.check()
            movable = self.movable(full)
            m = min(n, movable + 1)  # one fixed sink after the movable part, if any
            seq, tail = full[:m], full[m:]
            before = self.cost(seq)
            seq, improved = self.sweep(seq, movable)
            large = movable > self.s.full_up_to and self.near is not None
            if improved and large and self.cost(seq) > before * (1.0 - self.s.min_gain):
                full = np.concatenate((seq, tail))  # diminishing returns: stop here
                break
            if improved:
                use_windows = True
            elif use_windows and self.s.full_up_to < movable <= self.s.window_up_to:
                seq, improved = self.windows(seq, movable)
                use_windows = False  # until the next move
            full = np.concatenate((seq, tail))
            if not improved:
                break
        return full, objective([int(i) for i in full], self.p)

    # ------------------------------------------------------------------ moves
    def sweep(self, seq: np.ndarray, movable: int) -> tuple[np.ndarray, bool]:
        """Evaluate the candidates at once; apply the improving ones best first, each one found
        again and re-priced (exactly) after the moves before it."""
        st = _Prefix(seq, self.q, self.dxz)
        flat = _Prefix(seq, self.ones, self.dxz) if self.offset else None  # prices L
        full = movable <= self.s.full_up_to or self.near is None
        runs, revs = self._full(movable) if full else self._near(st, movable)
        max_len = movable - 1 if full else self.s.run_length
        delta = self.move_deltas(st, flat, runs, revs, max_len)
        start = self._both(st, flat)
        tol = _REL_TOL * abs(start)
        good = np.flatnonzero(delta < -tol)
        if len(good) == 0:
            return seq, False
        good = good[np.argsort(delta[good], kind="stable")]
        good = good[: 2 * movable if full else self.s.tries]
        n_runs = runs.shape[1]
        # each move by rooms: its first room, and the room it goes before (-1: the end)
        moves = np.concatenate((runs, np.vstack((revs[0], revs[1] * 0, revs[1] * 0, revs[1]))), 1)
        moves[3, n_runs:] += 1  # a reversal of a..b as (its first room, the room after b)
        picked = moves[:, good]
        first = seq[picked[0]]
        gap = np.where(picked[3] < movable, st.pad[np.minimum(picked[3], len(seq))], -1)
        found = np.vstack((good >= n_runs, first, picked[1:3], gap)).T.tolist()  # [count, 5]
        for is_rev, *where in found:
            mv = self._relocate(st, movable, bool(is_rev), *where)
            if mv is None:
                continue
            d, lo, hi = self.move_delta(st, flat, mv)
            if d < -_REL_TOL * abs(self._both(st, flat)):
                region = self._region(st.seq, mv)
                st.rewrite(lo, hi, region, self.q, self.dxz)
                if flat is not None:
                    flat.rewrite(lo, hi, region, self.ones, self.dxz)
        if self.cost(st.seq) < start - tol:
            return st.seq, True
        return seq, False

    def _both(self, st: _Prefix, flat: _Prefix | None) -> float:
        """The objective from the prefix arrays of the order and (for E_found) of its twin."""
        return st.cost if flat is None else st.cost - self.offset * flat.cost

    def move_deltas(
        self,
        st: _Prefix,
        flat: _Prefix | None,
        runs: np.ndarray,
        revs: np.ndarray,
        max_len: int,
    ) -> np.ndarray:
        """The objective's change for the run moves [4, count] then reversals [2, count]:
        E's from `st`, less offset times L's from its twin `flat` (None for E)."""
        delta = np.concatenate(
            (self._run_deltas(st, runs, max_len, self.q), self._rev_deltas(st, revs))
        )
        if flat is not None:
            delta -= self.offset * np.concatenate(
                (self._run_deltas(flat, runs, max_len, self.ones), self._rev_deltas(flat, revs))
            )
        return delta

    def move_delta(
        self, st: _Prefix, flat: _Prefix | None, mv: tuple[bool, int, int, int, int]
    ) -> tuple[float, int, int]:
        """One move's change of the objective and the positions [lo, hi) it rewrites."""
        d, lo, hi = self._delta_one(st, mv, self.q)
        if flat is not None:
            d -= self.offset * self._delta_one(flat, mv, self.ones)[0]
        return d, lo, hi

    @staticmethod
    def _relocate(
        st: _Prefix, movable: int, is_rev: bool, first: int, length: int, rev: int, gap: int
    ) -> tuple[bool, int, int, int, int] | None:
        """A move in positions (is_rev, a, L, rev, g) now, or None where it no longer fits."""
        a = int(st.pos[first])
        g = movable if gap < 0 else int(st.pos[gap])
        if is_rev:
            a, b = min(a, g - 1), max(a, g - 1)
            return (True, a, 0, 0, b) if 0 <= a < b < movable else None
        if a + length > movable or g > movable or a <= g <= a + length:
            return None
        return (False, a, length, rev, g)

    def _delta_one(
        self, st: _Prefix, mv: tuple[bool, int, int, int, int], q: np.ndarray
    ) -> tuple[float, int, int]:
        """The cost change of one move and the positions [lo, hi) it rewrites, for survival
        q [n]."""
        is_rev, a, length, rev, g = mv
        seq, w, c, e, dxz = st.seq, st.w, st.c, st.e, self.dxz
        if is_rev:
            return float(self._rev_deltas(st, np.array([[a], [g]]))[0]), a, g + 1
        run = seq[a : a + length].tolist()
        f, in_f, in_r = float(q[run[0]]), 0.0, 0.0
        for prev_, nxt in itertools.pairwise(run):
            in_f += dxz[prev_, nxt] * f
            in_r = q[nxt] * (dxz[nxt, prev_] + in_r)
            f *= q[nxt]
        h, t, inner = (run[-1], run[0], in_r) if rev else (run[0], run[-1], in_f)
        end = a + length
        pa, xa = st.ext[a], st.pad[end]
        old = w[end] * dxz[run[-1], xa] + w[a] * (e[a] + in_f)
        pg, zg, wg = st.ext[g], st.pad[g], w[g]
        enter = dxz[pg, h] + inner
        if g < a:
            d = (
                w[end] * dxz[pa, xa]
                + (f - 1.0) * (c[a] - c[g + 1])
                + wg * (enter + f * dxz[t, zg] - e[g])
            )
            return float(d - old), g, end
        if f < _MIN_FORWARD_SURVIVAL:
            return np.inf, a, g
        d = (
            w[a] * dxz[pa, xa]
            + (1.0 / f - 1.0) * (c[g] - c[end + 1])
            + wg / f * enter
            + wg * (dxz[t, zg] - e[g])
        )
        return float(d - old), a, g

    @staticmethod
    def _region(seq: np.ndarray, mv: tuple[bool, int, int, int, int]) -> np.ndarray:
        """What the move puts at the positions [lo, hi) it rewrites."""
        is_rev, a, length, rev, g = mv
        if is_rev:  # reverse seq[a..g]
            return seq[a : g + 1][::-1].copy()
        seg = seq[a : a + length]
        seg = seg[::-1] if rev else seg
        return np.concatenate((seg, seq[g:a]) if g < a else (seq[a + length : g], seg))

    def _full(self, movable: int) -> tuple[np.ndarray, np.ndarray]:
        """Every run move [4, count] and reversal [2, count] within the first `movable`
        positions (cached by size)."""
        cached = self._full_moves.get(movable)
        if cached is not None:
            return cached
        cols = []
        for length in range(1, movable):
            grid_a, grid_g = np.meshgrid(np.arange(movable - length + 1), np.arange(movable + 1))
            a, g = grid_a.ravel(), grid_g.ravel()
            ok = (g < a) | (g > a + length)
            a, g = a[ok], g[ok]
            for rev in (0, 1) if length > 1 else (0,):
                cols.append(np.vstack((a, np.full_like(a, length), np.full_like(a, rev), g)))
        out = (np.concatenate(cols, axis=1), np.vstack(np.triu_indices(movable, 1)))
        self._full_moves[movable] = out
        return out

    def _near(self, st: _Prefix, movable: int) -> tuple[np.ndarray, np.ndarray]:
        """Run moves [4, count] that put a run next to a near room of its new head or tail, or
        at either end; reversals [2, count] that make a near pair adjacent."""
        assert self.near is not None
        k = self.near.shape[1]
        seq = st.seq
        cols = []
        for length in range(1, min(self.s.run_length, movable - 1) + 1):
            na = movable - length + 1
            a = np.arange(na)
            for rev in (0, 1) if length > 1 else (0,):
                h = seq[a + length - 1] if rev else seq[a]
                t = seq[a] if rev else seq[a + length - 1]
                g = np.concatenate(
                    (
                        st.pos[self.near[h]] + 1,  # after a near room of the run's new head
                        st.pos[self.near[t]],  # before a near room of its new tail
                        np.zeros((na, 1), dtype=np.int64),
                        np.full((na, 1), movable, dtype=np.int64),
                    ),
                    axis=1,
                ).ravel()  # [na * (2k + 2)]
                ai = np.repeat(a, 2 * k + 2)
                ok = (g <= movable) & ((g < ai) | (g > ai + length))
                ai, g = ai[ok], g[ok]
                cols.append(np.vstack((ai, np.full_like(ai, length), np.full_like(ai, rev), g)))
        a1, b2 = np.arange(movable - 1), np.arange(1, movable)
        b1 = st.pos[self.near[st.ext[a1]]].ravel()  # new leg ext[a] – seq[b]
        a2 = st.pos[self.near[st.pad[b2 + 1]]].ravel()  # new leg seq[a] – pad[b+1]
        a1, b2 = np.repeat(a1, k), np.repeat(b2, k)
        aa, bb = np.concatenate((a1, a2)), np.concatenate((b1, b2))
        ok = (aa < bb) & (bb < movable)
        return np.concatenate(cols, axis=1), np.vstack((aa[ok], bb[ok]))

    def _rev_deltas(self, st: _Prefix, revs: np.ndarray) -> np.ndarray:
        """Cost change of reversing seq[a..b] for each column (a, b) of revs [2, count].

        The leg into position k (a < k ≤ b) is weighted W[a]·W[b+1]/W[k] once reversed."""
        a, b = revs
        w, c, e, dxz = st.w, st.c, st.e, self.dxz
        pa, xb = st.ext[a], st.pad[b + 1]
        sa, sb = st.seq[a], st.seq[b]
        return (
            w[a] * (dxz[pa, sb] - e[a])
            + w[b + 1] * (dxz[sa, xb] - e[b + 1])
            + w[a] * w[b + 1] * (st.u[b + 1] - st.u[a + 1])
            - (c[b + 1] - c[a + 1])
        )

    def _run_deltas(self, st: _Prefix, runs: np.ndarray, max_len: int, q: np.ndarray) -> np.ndarray:
        """Cost change of moving run seq[a : a+L] (reversed if rev) before position g, per
        column (a, L, rev, g) of runs [4, count], for survival q [n]."""
        w, c, e = st.w, st.c, st.e
        flat_d, stride = self.dxz.ravel(), self.dxz.shape[1]  # flat gathers are faster
        m = len(st.seq)
        f_tab, ends, inner_tab, out_tab = self._run_tables(st, max_len, q)
        delta = np.empty(runs.shape[1])
        back = runs[3] < runs[0]
        for moved_back in (True, False):
            i = np.flatnonzero(back if moved_back else ~back)
            a, length, rev, g = (row[i] for row in runs)
            flat = length * m + a  # [count]: index into the per-(L, a) tables
            oriented = flat + rev * ((max_len + 1) * m)  # ... and per-(rev, L, a)
            f = f_tab[flat]
            h, t = ends[0][oriented], ends[1][oriented]
            pg, zg, wg = st.ext[g], st.pad[g], w[g]
            # the leg into the run and the legs inside it; the leg out, less the leg it cuts
            enter = flat_d[pg * stride + h] + inner_tab[oriented]
            leave = flat_d[t * stride + zg] - e[g]
            if moved_back:
                delta[i] = (
                    out_tab[0][flat]
                    + (f - 1.0) * (c[a] - c[g + 1])
                    + wg * (enter + f * leave + (f - 1.0) * e[g])
                )
                continue
            with np.errstate(divide="ignore"):
                inv = 1.0 / f
            d = (
                out_tab[1][flat]
                + (inv - 1.0) * (c[g] - c[np.minimum(a + length + 1, m)])
                + wg * (inv * enter + leave)
            )
            # forward moves divide by f: skip near-certain runs, whose delta would be rounding
            d[f < _MIN_FORWARD_SURVIVAL] = np.inf
            delta[i] = d
        return delta

    def _run_tables(
        self, st: _Prefix, max_len: int, q: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """For every run seq[a : a+L], flattened as L·m + a (+ rev·(max_len+1)·m where its
        orientation matters): survival [(max_len+1)·m]; first and last room as placed
        [2, 2·(max_len+1)·m]; inner cost as placed [2·(max_len+1)·m]; the cost change of
        taking it out when it moves back / forward [2, (max_len+1)·m]."""
        seq, w, dxz = st.seq, st.w, self.dxz
        m = len(seq)
        pos = np.arange(m)
        f_tab = np.zeros((max_len + 1, m))  # row L: runs of length L
        ends = np.zeros((2, 2, max_len + 1, m), dtype=np.int64)  # [first/last, rev, L, a]
        inner = np.zeros((2, max_len + 1, m))  # [rev, L, a]
        out = np.zeros((2, max_len + 1, m))  # [back/forward, L, a]
        f = q[seq].copy()  # [m]
        in_f, in_r = np.zeros(m), np.zeros(m)
        last = seq.copy()
        for length in range(1, max_len + 1):
            if length > 1:
                nxt = seq[np.minimum(pos + length - 1, m - 1)]
                in_f = in_f + dxz[last, nxt] * f
                in_r = q[nxt] * (dxz[nxt, last] + in_r)  # the new room goes in front
                f = f * q[nxt]
                last = nxt
            end = np.minimum(pos + length, m)
            xa = st.pad[end]
            old = w[end] * dxz[last, xa] + w[:m] * (st.e[:m] + in_f)  # legs into a..a+L
            bridge = dxz[st.ext[:m], xa]  # the leg that closes the gap
            f_tab[length] = f
            ends[:, 0, length] = (seq, last)
            ends[:, 1, length] = (last, seq)
            inner[:, length] = (in_f, in_r)
            out[:, length] = (w[end] * bridge - old, w[:m] * bridge - old)
        return f_tab.ravel(), ends.reshape(2, -1), inner.ravel(), out.reshape(2, -1)

    # ------------------------------------------------------------------ windows
    def windows(self, seq: np.ndarray, movable: int) -> tuple[np.ndarray, bool]:
        """Re-order runs of `window` rooms (within the first `movable`) exactly; apply the
        improving, non-overlapping ones best first."""
        width = min(self.s.window, movable)
        if width < 3:
            return seq, False
        st = _Prefix(seq, self.q, self.dxz)
        m = len(seq)
        starts = np.arange(movable - width + 1)  # [B]
        win = seq[starts[:, None] + np.arange(width)]  # [B, width]
        entry = self.dxz[st.ext[starts][:, None], win]  # [B, width]
        after = st.pad[np.minimum(starts + width, m)]  # [B]: next room, or n for none
        end = self.dxz[win, after[:, None]]  # [B, width]
        dist = self.dxz[win[:, :, None], win[:, None, :]]  # [B, width, width]
        # E_found's offset, as a share of the weight W[start] the window's legs are priced from
        offset = self.offset / st.w[starts]  # [B]
        new = np.take_along_axis(
            win, _held_karp(1.0 - self.q[win], entry, dist, end, offset), axis=1
        )  # [B, width]
        # the windows' cost before and after, both weighted from W[start]
        gain = np.array(
            [
                self._window_cost(st, r, win[i]) - self._window_cost(st, r, new[i])
                for i, r in enumerate(starts.tolist())
            ]
        )
        before = self.cost(seq)
        tol = _REL_TOL * abs(before)
        busy = np.zeros(m + 1, dtype=bool)
        out = seq.copy()
        improved = False
        for i in np.argsort(-gain, kind="stable").tolist():
            r = int(starts[i])
            if gain[i] <= tol:
                break
            if busy[r : r + width + 1].any():
                continue
            busy[r : r + width + 1] = True
            out[r : r + width] = new[i]
            improved = True
        if improved and self.cost(out) < before - tol:
            return out, True
        return seq, False

    def _window_cost(self, st: _Prefix, r: int, rooms: np.ndarray) -> float:
        """Cost of the legs into positions r..r+len(rooms) with rooms placed at r.."""
        path = np.concatenate(([st.ext[r]], rooms, [st.pad[min(r + len(rooms), len(st.seq))]]))
        q = np.concatenate(([1.0], np.cumprod(self.q[rooms])))  # [width + 1]
        return float(np.dot(self.dxz[path[:-1], path[1:]], st.w[r] * q - self.offset))
