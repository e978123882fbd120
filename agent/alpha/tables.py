"""Scoring α on the tables: a sampled PA-MCTS policy per reachable cell, evaluated exactly (``score="tables"``)."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from agent.alpha.config import (
    JACKKNIFE_GROUPS,
    MIN_SEARCHES,
    ROUND_SEARCHES,
    SEARCH_TOTAL,
    TABLES_Z,
    SweepConfig,
    SweepResult,
)
from agent.alpha.episodes import crn_seed
from agent.models import ParamError
from agent.pamcts import QFn, choose, mix
from agent.search.types import Budget


def _successors(tables: Any, cell: int, actions: Any) -> list[int]:
    """The cells that ``actions`` taken in ``cell`` can lead to without ending the episode."""
    a = np.asarray(actions)
    return [int(n) for n in tables.nxt[cell, a][(tables.probs[cell, a] > 0.0) & ~tables.done[cell, a]]]


def reachable(tables: Any, cell: int) -> set[int]:
    """The cells some sequence of actions reaches from ``cell`` (episode-ending moves excluded)."""
    seen, todo = {cell}, [cell]
    while todo:
        for n in _successors(tables, todo.pop(), range(tables.n_actions)):
            if n not in seen:
                seen.add(n)
                todo.append(n)
    return seen


def _plateau_pick(grid: list[float], est: np.ndarray) -> int:
    """The index of the α a tables sweep chooses among those tied (to rounding) at the best score.

    α = 1 if it is among them: its value is exact (greedy Q, no search). Otherwise the middle of the
    longest run of tied neighbours in the grid (ties to the larger α): α that took the same action after
    every sampled search tie exactly, and at the edges of such a plateau the first unseen difference to
    the worse α beside it is the likeliest. (A sweep with few searches at FrozenLake p = 1/3 and 500
    iterations tied α = 0.05–0.6; 171 searches a cell put α = 0.6 at 0.784 against 0.855 for 0.1–0.4.)
    """
    top = max(round(float(e), 12) for e in est)
    tied = [round(float(e), 12) == top for e in est]
    if tied[-1] and grid[-1] == 1.0:
        return len(grid) - 1
    runs, i = [], 0  # (first, last) index of every run of tied neighbours
    for is_tied, run in itertools.groupby(tied):
        n = len(list(run))
        if is_tied:
            runs.append((i, i + n - 1))
        i += n
    lo, hi = max(runs, key=lambda r: (r[1] - r[0], r[1]))
    return (lo + hi + 1) // 2


class TablesSweep:
    """``select_alpha(score="tables")``: every α scored by exact evaluation of its sampled per-cell policy.

    ``config.searches=K``: K searches at every reached cell, one round. ``None``: adaptive rounds (the
    package docstring) until every α is settled against the leader or the searches reach the cap
    (``SEARCH_TOTAL`` spread over the reachable cells, at least ``MIN_SEARCHES`` each).
    """

    def __init__(self, search: Any, q_fn: QFn, config: SweepConfig, seed: int = 0,
                 start: tuple[Any, int] | None = None, cancelled: Callable[[], bool] | None = None) -> None:
        from agent.models.tabular import TabularState

        self.t0 = time.perf_counter()
        self.search, self.config, self.seed, self.cancelled = search, config, seed, cancelled
        self.grid = list(config.grid)
        model = search.model
        self.tb = tb = model.tables
        self.n_cells, self.n_a, _ = tb.probs.shape
        self.cell0, self.step0 = (tb.start, 0) if start is None else (int(start[0].cell), int(start[1]))
        n_reach = len(reachable(tb, self.cell0))
        self.adaptive = config.searches is None
        self.cap = n_reach * max(MIN_SEARCHES, math.ceil(SEARCH_TOTAL / n_reach))  # the rounds spend at most this
        self.k0 = ROUND_SEARCHES if self.adaptive else config.searches
        self.n_groups = ROUND_SEARCHES if self.adaptive else min(config.searches, JACKKNIFE_GROUPS)
        self.budget = Budget(iterations=config.iterations)
        self.qs = [np.asarray(q_fn(TabularState(c, self.step0)), dtype=np.float64) for c in range(self.n_cells)]
        self.greedy = [int(np.argmax(q)) for q in self.qs]
        # acts[c][i, k]: the action of α_i after search k at cell c (search k has the same seed in every
        # round and for every α); cells never searched (unreachable, or cut by the time budget) take the
        # greedy-Q action, as α = 1 does
        self.acts: dict[int, np.ndarray] = {}
        self.stopped, self.searches = False, 0
        # p_go[c, a, c']: probability that (c, a) moves to c' and the episode goes on; the expected reward
        # of the move made at step t is r0 + r1 * (t + 1).
        self.p_go = np.zeros((self.n_cells, self.n_a, self.n_cells))
        ci, ai, _ = np.indices(tb.probs.shape)
        np.add.at(self.p_go, (ci, ai, tb.nxt), np.where(tb.done, 0.0, tb.probs))
        self.r0, self.r1 = (tb.probs * tb.rbase).sum(axis=-1), (tb.probs * tb.rstep).sum(axis=-1)
        self.end = min(model.max_steps, self.step0 + config.horizon)

    def stop_now(self) -> bool:
        """Whether the sweep was cancelled or ran out of its time budget (then it stays stopped)."""
        limit = self.config.time_budget_s
        if (self.cancelled is not None and self.cancelled()) or (
                limit is not None and time.perf_counter() - self.t0 > limit):
            self.stopped = True
        return self.stopped

    def search_cell(self, c: int, n: int) -> None:
        """``n`` more searches at cell ``c``: the action every α takes after each of them."""
        from agent.models.tabular import TabularState

        have = self.acts[c].shape[1] if c in self.acts else 0
        g = np.array([self.search.search(TabularState(c, self.step0), self.step0, self.budget,
                                         crn_seed(self.seed, c, k, 3)).values for k in range(have, have + n)])
        new = np.empty((len(self.grid), n), np.int64)
        for i, a in enumerate(self.grid):  # the planner's own mix and choice, on all n searches at once
            qa = self.qs[c] if a > 0 else None
            new[i] = choose(mix(qa, g, a), qa)
        self.acts[c] = new if c not in self.acts else np.concatenate([self.acts[c], new], axis=1)
        self.searches += n

    def induction(self, flat_pi: np.ndarray, keep: bool = False) -> tuple[np.ndarray, list[np.ndarray]]:
        """Backward induction over the steps left: each policy's expected undiscounted return from
        every cell at ``step0`` (and, with ``keep``, the values at every step, ``step0`` first)."""
        # per policy: the cell-to-cell matrix and the expected reward, the actions averaged out once
        m = np.einsum("rca,cad->rcd", flat_pi, self.p_go)
        b0, b1 = np.einsum("rca,ca->rc", flat_pi, self.r0), np.einsum("rca,ca->rc", flat_pi, self.r1)
        v = np.zeros((flat_pi.shape[0], self.n_cells, 1))
        kept = [v[..., 0]]
        for t in range(self.end - 1, self.step0 - 1, -1):
            v = (b0 + b1 * (t + 1))[..., None] + m @ v
            if keep:
                kept.append(v[..., 0])
        return v[..., 0], kept[::-1]

    def policies(self) -> np.ndarray:
        """π[i, j, c, a]: replicate j = 0 uses all searches, j = 1..G leaves group j-1 out (jackknife;
        search k of a cell is in group k mod G)."""
        n_cells, n_a, n_groups = self.n_cells, self.n_a, self.n_groups
        counts = np.zeros((len(self.grid), n_cells, n_a))
        gcounts = np.zeros((len(self.grid), n_groups, n_cells, n_a))
        k_c, sizes = np.ones(n_cells), np.zeros((n_groups, n_cells))
        for c in range(n_cells):
            if c not in self.acts:
                counts[:, c, self.greedy[c]] = 1.0
                continue
            onehot = np.eye(n_a)[self.acts[c]]  # (α, K_c, A)
            counts[:, c] = onehot.sum(axis=1)
            k_c[c] = onehot.shape[1]
            for g in range(n_groups):
                gcounts[:, g, c] = onehot[:, g::n_groups].sum(axis=1)
                sizes[g, c] = len(range(g, onehot.shape[1], n_groups))
        full = counts / k_c[None, :, None]
        jack = (counts[:, None] - gcounts) / (k_c[None, None, :, None] - sizes[None, :, :, None])
        return np.concatenate([full[:, None], jack], axis=1)

    def jack_se(self, x: np.ndarray) -> np.ndarray:
        """The jackknife standard error of each row's estimate from its ``n_groups`` leave-out values."""
        g = self.n_groups
        return np.sqrt((g - 1) / g * ((x - x.mean(axis=1, keepdims=True)) ** 2).sum(axis=1))

    def influence(self, full: np.ndarray) -> np.ndarray:
        """H[i, c, a] = Σ_t occupancy_t(c) · Q_t(c, a) under α_i's policy: how its value moves with the
        probability of action a at cell c (the weights that spread an adaptive round's searches)."""
        _, vs = self.induction(full, keep=True)
        occ = np.zeros((len(self.grid), self.n_cells))
        occ[:, self.cell0] = 1.0
        m = np.einsum("rca,cad->rcd", full, self.p_go)
        h = np.zeros_like(full)
        for j, t in enumerate(range(self.step0, self.end)):
            q_t = (self.r0 + self.r1 * (t + 1))[None] + np.einsum("cad,rd->rca", self.p_go, vs[j + 1])
            h += occ[..., None] * q_t
            occ = np.einsum("rc,rcd->rd", occ, m)
        return h

    def explore(self) -> None:
        """Search (``k0`` times) every cell that some α reaches from the start and has not been searched."""
        seen, todo = {self.cell0}, [self.cell0]
        while todo:
            c = todo.pop(0)
            if c not in self.acts:
                if self.stop_now():
                    return
                self.search_cell(c, self.k0)
            for n in _successors(self.tb, c, np.unique(self.acts[c])):  # the cells any α can reach next
                if n not in seen:
                    seen.add(n)
                    todo.append(n)

    def next_round(self, pi: np.ndarray, best: int, unsettled: np.ndarray) -> np.ndarray:
        """The searches to add at each cell (whole groups, half the searches so far in all), where the open
        comparisons are noisiest: Var(α − leader) ≈ Σ_c S_c² / K_c with S_c the spread of one search's
        linearised effect (at least as if one search in K_c + 1 had taken the action that moves the value
        most, so a cell whose searches all agreed is not left out); each group goes to the cell where it
        lowers that sum most."""
        n_groups = self.n_groups
        h = self.influence(pi[:, 0])
        spread = np.zeros(self.n_cells)
        k_c = np.zeros(self.n_cells)
        for c, ac in self.acts.items():
            k_c[c] = ac.shape[1]
            for i in np.flatnonzero(unsettled):
                psi = h[i, c, ac[i]] - h[best, c, ac[best]]
                floor = (np.ptp(h[i, c]) + np.ptp(h[best, c])) / math.sqrt(ac.shape[1] + 1)
                spread[c] = max(spread[c], float(psi.std()), floor)
        units = min(self.cap - self.searches, max(n_groups, self.searches // 2)) // n_groups
        add = np.zeros(self.n_cells, np.int64)
        for _ in range(units):
            kk = k_c + add
            gain = np.where(kk > 0, spread ** 2 * n_groups / np.maximum(kk * (kk + n_groups), 1.0), -1.0)
            c = int(np.argmax(gain))
            if gain[c] <= 0.0:
                break
            add[c] += n_groups
        return add

    def run(self) -> SweepResult:
        """The rounds of searches, then every α's exact score under its sampled policy."""
        grid, n_groups = self.grid, self.n_groups
        need_search = any(a < 1.0 for a in grid)
        rounds, history = 0, []
        while True:
            rounds += 1
            if need_search:
                self.explore()
            if self.stopped and not self.acts:
                raise ParamError("time_budget_s", "the sweep was stopped before any cell was searched")
            pi = self.policies()
            vals = self.induction(pi.reshape(-1, self.n_cells, self.n_a))[0].reshape(pi.shape[:3])[:, :, self.cell0]
            est, jack = vals[:, 0], vals[:, 1:]
            best = _plateau_pick(grid, est)
            # paired with the leader: an α is settled once it cannot be more than ``tolerance`` better than
            # the leader (its paired difference's upper bound, TABLES_Z jackknife s.e. up, ≤ tolerance)
            unsettled = est - est[best] + TABLES_Z * self.jack_se(jack - jack[best]) > self.config.tolerance
            unsettled[best] = False
            history.append([a for i, a in enumerate(grid) if unsettled[i] or i == best])
            if (not self.adaptive or not need_search or not unsettled.any() or self.stopped
                    or self.cap - self.searches < n_groups):
                break
            add = self.next_round(pi, best, unsettled)
            if not add.any():
                break
            for c in np.flatnonzero(add):
                for _ in range(int(add[c]) // n_groups):  # the time budget is checked between groups
                    if self.stop_now():
                        break
                    self.search_cell(int(c), n_groups)
        return self._result(est, jack, best, rounds, history)

    def _result(self, est: np.ndarray, jack: np.ndarray, best: int, rounds: int,
                history: list[list[float]]) -> SweepResult:
        grid = self.grid
        se = self.jack_se(jack)
        close = est - est[best] + np.maximum(self.jack_se(jack - jack[best]), 1e-12) >= 0.0
        most = max((ac.shape[1] for ac in self.acts.values()), default=0)
        return SweepResult(alpha=grid[best], scores={a: float(est[i]) for i, a in enumerate(grid)},
                           stderr={a: float(se[i]) for i, a in enumerate(grid)}, episodes={a: most for a in grid},
                           iterations=self.config.iterations, wall_s=time.perf_counter() - self.t0, rounds=rounds,
                           cancelled=bool(self.cancelled is not None and self.cancelled()), history=history,
                           searches=self.searches, score="tables", cells=len(self.acts),
                           tied=[a for i, a in enumerate(grid) if close[i]], tie=bool(close.all()) and len(grid) > 1)
