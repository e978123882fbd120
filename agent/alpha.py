"""α-selection: a quick low-iteration PA-MCTS sweep over an α grid on the changed model.

One implementation serves ``pamcts select-alpha``, ``evaluate --alpha auto``, ``reproduce`` and the
agent daemon. Short simulated episodes are played on the *model* (the up-to-date generative model,
not the world) with few iterations per decision. Common random numbers: episode i uses the same
start state, the same transition noise at step k and the same search seed at step k for every α, so
score differences come from α, not from luck. An episode is played for every α at once
(:func:`play_together`): the α that have acted alike so far share their state, so one search serves
them all, and where the search's values do not depend on its seed (``seed_free``) each (state, step) is
searched once per sweep. Successive halving prunes bad α: every surviving α is scored on the same
episodes, the better half survives, and each round adds ``episodes`` more (8, 16, 24, … episodes a
survivor). It prunes on rank alone (ties: below).

Ties. Scores a few simulated episodes apart often cannot tell α apart. Every sweep reports the α not
clearly worse than the best scored one (``tied``: paired differences on the episodes they all played,
less than one standard error below zero) and, when every α scored is among them, ``tie``. How it then
picks (``ties``): ``"best"`` (the paper's) takes the best mean, ties to the larger α, and halving keeps
the larger of two equal α; ``"smallest"`` (the tabular preset's) takes the smallest α not clearly worse
than the best among the last survivors, and halving keeps the smaller and never drops the smallest α
of the grid, which the sweep falls back to where it cannot tell α apart. The smallest α leans least on the
stale Q and most on the search on the up-to-date model, whose decisions only get better with more
budget; on the generated quality suite an episode sweep's α measured below α = 0 itself on tabular
models and the exact score (below) picks α = 0 on every cell (docs/defaults.md), so their preset mixes
with α = 0 unless a sweep is asked for, and a sweep's ties go the same way. The tables score reports
its ties the same way (jackknife standard errors) and keeps its own pick among exactly tied α.

Racing (``racing=z``) prunes only α that are *clearly* worse: thanks to the
common random numbers, α and the leader are compared episode by episode, and α is dropped when its
mean paired difference to the leader is more than ``z`` standard errors below zero. Survivors double
their episodes each round until one α is left or ``max_episodes`` is reached. Where the scores cannot
tell the α apart (every α scores ≈ 0 on a sparse reward), nothing is dropped on a tie, and the
finalists are compared on many more episodes than halving gives them.

Scoring on the tables (``score="tables"``, tabular models only) plays no
episodes at all. The search does not depend on α, so the searches from every reachable cell (common
random numbers: search k of a cell has the same seed for every α) give, for every α at once, the
action PA-MCTS would take after each of them: an estimate of PA-MCTS's action distribution per cell.
That stochastic policy is then evaluated *exactly*, by backward induction over the steps on the
model's transition tables, so an α is scored by its expected episode return with no outcome noise —
the noise that keeps episode sweeps from telling success rates a few points apart. Its standard
error (jackknife over groups of searches) is the search noise left. One approximation: a cell's
action distribution is searched at the sweep's start step and used at every step.

Scored exactly (``score="exact"``, the tabular preset's; also ``"tables"`` where the search allows it):
where the search is seed-free (the tabular preset's exact leaf: its values at a cell and step are the
optimal discounted values of its model, whatever the seed and the budget), PA-MCTS's policy is known
at every cell and step without sampling: the search's values of all cells at step t at once
(``exact_values``) mixed with the stale Q of step t. Each α's expected return over the whole horizon
is then computed by backward induction, exactly: no outcome noise and no search noise, so every
sweep seed picks the same α, and the best expected return wins (ties within :data:`EXACT_TIE`: the
tie rule). Where the search is not seed-free, ``"exact"`` plays episodes.

``searches=K`` runs one round of K searches at every reachable cell. By default (``searches=None``)
the searches come in adaptive rounds: ``ROUND_SEARCHES`` at every reachable cell first; then, while
some α could still be more than ``tolerance`` better than the leader (its jackknife-paired
difference to the leader plus ``TABLES_Z`` standard errors), another half of the searches so far,
spent where those open comparisons are noisiest. A cell's share follows the linearised effect of one
search there (how its action moves the value: the cell's occupancy times the action's Q, both under
the policy's own evaluation), so a cell that the contending policies rarely visit, or where every
search agrees, gets few. The rounds never spend more than ``SEARCH_TOTAL`` spread over the
reachable cells, at least ``MIN_SEARCHES`` each (what one round used to spend). Where the choice is plain after
one round, that is all it costs.
"""

from __future__ import annotations

import copy
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.pamcts import Planner, QFn, choose, first_max, mix
from agent.search.types import Budget, now

DEFAULT_GRID = tuple(round(0.05 * i, 2) for i in range(21))
SWEEP_ITERATIONS = 25  # iterations per decision of a sweep that is not told otherwise
DEFAULT_MAX_EPISODES = 256  # racing: episodes per α at most
# score="tables": the most searches the adaptive rounds spend, spread over the cells reachable from the
# start (FrozenLake's 6 cells: 171 each, the Cliff's 37: 32 each)
SEARCH_TOTAL = 1024
MIN_SEARCHES = 32
JACKKNIFE_GROUPS = 200  # at most this many jackknife replicates (delete-one up to 200 searches a cell)
# score="tables" with searches=None (adaptive): the first round's searches a cell, which are also the
# jackknife's groups; an α is settled once its paired difference to the leader plus TABLES_Z standard
# errors is at most ``tolerance`` (DEFAULT_TOLERANCE, in return units): it cannot be much better
ROUND_SEARCHES = 16
TABLES_Z = 2.0
DEFAULT_TOLERANCE = 0.01
EXACT_TIE = 1e-9  # score="tables" on a seed-free search: α within this of the best expected return are tied
SCORES = ("episodes", "margin", "tables", "exact", "auto")
#: How a sweep of simulated episodes picks among α it cannot tell apart (the module docstring: ties).
TIE_RULES = ("best", "smallest")


@dataclass
class SweepResult:
    """The chosen α and the evidence: mean return and standard error per α (over its episodes)."""

    alpha: float
    scores: dict[float, float]
    stderr: dict[float, float]
    episodes: dict[float, int]
    iterations: int
    wall_s: float
    rounds: int
    cancelled: bool = False
    history: list[list[float]] = field(default_factory=list)  # survivors of each round
    searches: int = 0  # searches run
    shared: int = 0  # decisions that reused a search run for another α (see :func:`play_together`)
    score: str = "episodes"  # how α were scored: "episodes" / "margin" (simulated), "tables" (a sampled policy
    # per cell evaluated exactly) or "exact" (the policy known at every cell and step, evaluated exactly)
    cells: int = 0  # score="tables": cells searched (``episodes`` then holds the most searches a cell)
    tied: list[float] = field(default_factory=list)  # the α not clearly worse than the best (docstring: ties)
    tie: bool = False  # every α scored is within one standard error of the best: the sweep cannot tell them apart

    def to_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "scores": {str(a): s for a, s in self.scores.items()},
                "stderr": {str(a): s for a, s in self.stderr.items()},
                "episodes": {str(a): n for a, n in self.episodes.items()}, "iterations": self.iterations,
                "wall_s": self.wall_s, "rounds": self.rounds, "cancelled": self.cancelled,
                "searches": self.searches, "shared": self.shared, "score": self.score, "cells": self.cells,
                "tied": self.tied, "tie": self.tie}


def _seed(*xs: int) -> int:
    """A cheap, well-mixed 32-bit seed from integers (splitmix64 steps; SeedSequence costs ~15 µs)."""
    h = 0x9E3779B97F4A7C15
    for x in xs:
        h = (h ^ (x & 0xFFFFFFFFFFFFFFFF)) * 0xBF58476D1CE4E5B9 & 0xFFFFFFFFFFFFFFFF
        h ^= h >> 31
    return h & 0xFFFFFFFF


def mixed_actions(q: np.ndarray | None, g: np.ndarray, alphas: Sequence[float]) -> list[int]:
    """The action a :class:`~agent.pamcts.Planner` with each α of ``alphas`` takes from the search values
    ``g`` and a finite stale ``q`` (None where every α is 0): :func:`~agent.pamcts.mix` then
    :func:`~agent.pamcts.choose_one`, with the same floating-point operations (on Python floats: numpy's
    calls cost more than the few actions they compare)."""
    gl = g.tolist()
    ql = q.tolist() if q is not None else None
    tried = [v == v for v in gl]
    acts = []
    for a in alphas:
        if a == 1.0:
            row = ql
        elif a == 0.0:  # 0·q + 1·g is g itself
            row = [v if ok else -math.inf for v, ok in zip(gl, tried, strict=True)]
        else:
            b = 1.0 - a
            row = [a * x + b * v if ok else -math.inf for x, v, ok in zip(ql, gl, tried, strict=True)]
        if any(math.isfinite(v) for v in row):
            acts.append(first_max(row))
        else:  # the search had nothing: greedy on Q, or action 0 without one (α = 0)
            acts.append(int(np.argmax(q)) if a > 0 and q is not None else 0)
    return acts


@dataclass
class _Branch:
    """The α of one sweep episode that are in the same state at the same step with the same transition
    stream (common random numbers), and each α's return so far."""

    alphas: list[float]
    totals: list[float]
    state: Any
    t: int
    rng: np.random.Generator


def _merged(branches: list[_Branch], model: Any) -> list[_Branch]:
    """``branches`` with those in the same state at the same step, with their streams at the same place,
    made one: from there their α play the same episode."""
    by_key: dict[tuple, list[_Branch]] = {}
    for b in branches:
        by_key.setdefault((model.key(b.state), b.t), []).append(b)
    out = []
    for group in by_key.values():
        while group:
            first, rest = group[0], group[1:]
            if rest:
                place = first.rng.bit_generator.state
                same = [b for b in rest if b.rng.bit_generator.state == place]
                first = _Branch(first.alphas + [a for b in same for a in b.alphas],
                                first.totals + [x for b in same for x in b.totals], first.state, first.t, first.rng)
                rest = [b for b in rest if all(b is not x for x in same)]
            out.append(first)
            group = rest
    return out


def play_together(search: Any, q_fn: QFn | None, alphas: Sequence[float], episode: int, seed: int, horizon: int,
                  budget: Budget, start: tuple[Any, int] | None = None, margin: bool = False,
                  memo: dict | None = None) -> tuple[dict[float, float], int, int]:
    """:func:`play` for every α of ``alphas`` at once: the same returns, with one search per state.

    PA-MCTS mixes Q in outside the tree, so at a given state, step and decision seed the search returns
    the same Ḡ for every α. The α in the same state at the same step, with their transition streams at
    the same place (common random numbers), play on as one branch, with one search and one Q a step; a
    branch splits where its α choose differently, each part going on with its own copy of the stream,
    and branches that meet again merge. ``memo`` (a dict kept over a sweep's episodes) keeps the values of
    the searches whose result does not depend on their seed (``search.seed_free(t, budget)``) by state and
    step. Returns the returns by α, the searches run, and the decisions that reused a search run for
    another α or another episode."""
    if getattr(search, "reuse", False):  # its results depend on the decisions before, not only on the state
        raise ValueError("a search that keeps its graph between decisions (reuse=True) cannot be shared")
    if not hasattr(search, "seed_free"):  # a search that does not say keeps its seed's word
        memo = None
    model = search.model
    rng = np.random.default_rng(_seed(seed, episode, 2))
    if start is None:
        state, t = model.initial(np.random.default_rng(_seed(seed, episode))), 0
    else:
        state, t = start
    grid = sorted(float(a) for a in alphas)
    branches = [_Branch(grid, [0.0] * len(grid), state, t, rng)]
    returns: dict[float, float] = {}
    counts = [0, 0]  # searches run, decisions that reused one
    for k in range(horizon):
        going = []
        for b in branches:
            if b.t >= model.max_steps:
                returns.update(zip(b.alphas, b.totals, strict=True))
                continue
            acts = _actions(search, q_fn, b, budget, _seed(seed, episode, k, 1), memo, counts)
            choices = sorted(set(acts))
            streams = [copy.deepcopy(b.rng) for _ in choices[1:]] + [b.rng]
            for action, stream in zip(choices, streams, strict=True):
                nstate, r, term = model.step(b.state, action, stream)
                gain = r * model.margin(nstate) if margin else r
                sel = [i for i, x in enumerate(acts) if x == action]
                part = _Branch([b.alphas[i] for i in sel], [b.totals[i] + gain for i in sel], nstate, b.t + 1, stream)
                if term:
                    returns.update(zip(part.alphas, part.totals, strict=True))
                else:
                    going.append(part)
        branches = _merged(going, model) if len(going) > 1 else going
        if not branches:
            break
    for b in branches:
        returns.update(zip(b.alphas, b.totals, strict=True))
    return returns, counts[0], counts[1]


def _actions(search: Any, q_fn: QFn | None, b: _Branch, budget: Budget, seed: int, memo: dict | None,
             counts: list[int]) -> list[int]:
    """The action of each α of ``b`` at its state: the search run there (or its values kept in ``memo``,
    with the actions already mixed from them) mixed with the stale Q; ``counts``: searches run and
    decisions that reused one, updated."""
    model = search.model
    searching = sum(1 for a in b.alphas if a < 1.0)
    key = (model.key(b.state), b.t) if memo is not None and searching else None
    g, known = memo.get(key, (None, None)) if key is not None else (None, None)
    if known is not None and all(a in known for a in b.alphas):
        counts[1] += searching
        return [known[a] for a in b.alphas]
    q = np.asarray(q_fn(b.state), dtype=np.float64) if q_fn is not None and max(b.alphas) > 0 else None
    if not searching:
        return mixed_actions(q, np.full(model.n_actions, np.nan), b.alphas)
    free = key is not None and (known is not None or search.seed_free(b.t, budget))
    if g is not None:
        counts[1] += searching
    else:  # a seed-free search has its values after one trial per action: more trials only repeat them
        run = Budget(iterations=search.n_actions) if free else budget
        g = search.search(b.state, b.t, run, seed, deadline=run.deadline(now())).values
        counts[0] += 1
        counts[1] += searching - 1
    acts = mixed_actions(q, g, b.alphas)
    if free:
        known = memo.setdefault(key, (g, {}))[1]
        known.update(zip(b.alphas, acts, strict=True))
    return acts


def play(planner: Planner, episode: int, seed: int, horizon: int, budget: Budget,
         start: tuple[Any, int] | None = None, margin: bool = False) -> float:
    """Undiscounted return of one short episode on the planner's model (common random numbers).

    ``margin``: each reward is weighted by the model's ``margin`` of the state it leads to (how far
    that state is from ending the episode), a score that keeps growing with how safely α plays when
    every α survives the horizon."""
    model = planner.search.model
    # One transition stream per episode: every model step draws a fixed number of variates, so step
    # k sees the same noise whatever α chose before it.
    rng = np.random.default_rng(_seed(seed, episode, 2))
    if start is None:
        state, t = model.initial(np.random.default_rng(_seed(seed, episode))), 0
    else:
        state, t = start
    total = 0.0
    for k in range(horizon):
        if t >= model.max_steps:
            break
        d = planner.decide(state, t, budget, _seed(seed, episode, k, 1))
        state, r, term = model.step(state, d.action, rng)
        total += r * model.margin(state) if margin else r
        t += 1
        if term:
            break
    return total


def check_racing(racing: float | None, episodes: int, max_episodes: int) -> None:
    """Reject racing options out of range (a ``ParamError`` naming the option and the accepted range)."""
    if racing is None:
        return
    if not (math.isfinite(racing) and racing > 0):
        raise ParamError("racing", f"{racing!r} is outside the accepted range (0, inf)")
    if max_episodes < episodes:
        raise ParamError("max_episodes", f"{max_episodes!r} is outside the accepted range [episodes = {episodes}, inf)")


def check_score(score: str, tabular: bool | None, racing: float | None = None, searches: int | None = None,
                tolerance: float = DEFAULT_TOLERANCE, has_margin: bool | None = None) -> str:
    """The scoring rule ``score`` resolves to ("auto" → "tables" on a ``tabular`` model, else "margin" on a
    model with a ``margin``, else "episodes"; "exact" → "episodes" with ``racing``, which prunes simulated
    episodes; ``tabular=None``: model not known yet, "auto" kept); a ``ParamError`` naming the option it
    cannot take."""
    if score not in SCORES:
        raise ParamError("score", f"{score!r}; accepted: {', '.join(SCORES)}")
    if score == "exact" and tabular is False:
        raise ParamError("score", "'exact' needs a tabular model (frozenlake, cliffwalking)")
    if score == "exact" and racing is not None:
        score = "episodes"
    if score == "auto" and tabular is not None:  # racing prunes simulated episodes: not the tables
        score = "tables" if tabular and racing is None else "margin" if has_margin else "episodes"
    if score == "tables" and tabular is False:
        raise ParamError("score", "'tables' needs a tabular model (frozenlake, cliffwalking)")
    if score == "margin" and has_margin is False:
        raise ParamError("score", "'margin' needs a model with a margin(state) (cartpole)")
    if score == "tables" and racing is not None:
        raise ParamError("racing", "prunes simulated episodes: it cannot be combined with score='tables'")
    if searches is not None and searches < 2:
        raise ParamError("searches", f"{searches!r} is outside the accepted range [2, inf)")
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ParamError("tolerance", f"{tolerance!r} is outside the accepted range [0, inf)")
    return score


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


def _tables_sweep(search: Any, q_fn: QFn, grid: list[float], iterations: int, searches: int | None, horizon: int,
                  time_budget_s: float | None, seed: int, start: tuple[Any, int] | None,
                  cancelled: Callable[[], bool] | None, tolerance: float) -> SweepResult:
    """``select_alpha(score="tables")``: every α scored by exact evaluation of its sampled per-cell policy.

    ``searches=K``: K searches at every reached cell, one round. ``searches=None``: adaptive rounds
    (see the module docstring) until every α is settled against the leader or the searches reach the
    cap (``SEARCH_TOTAL`` spread over the reachable cells, at least ``MIN_SEARCHES`` each).
    """
    from agent.models.tabular import TabularState

    t0 = time.perf_counter()
    model = search.model
    tb = model.tables
    n_cells, n_a, _ = tb.probs.shape
    cell0, step0 = (tb.start, 0) if start is None else (int(start[0].cell), int(start[1]))
    n_reach = len(reachable(tb, cell0))
    adaptive = searches is None
    cap = n_reach * max(MIN_SEARCHES, math.ceil(SEARCH_TOTAL / n_reach))  # the rounds spend at most this
    k0 = ROUND_SEARCHES if adaptive else searches
    n_groups = ROUND_SEARCHES if adaptive else min(searches, JACKKNIFE_GROUPS)
    budget = Budget(iterations=iterations)
    qs = [np.asarray(q_fn(TabularState(c, step0)), dtype=np.float64) for c in range(n_cells)]
    greedy = [int(np.argmax(q)) for q in qs]
    # acts[c][i, k]: the action of α_i after search k at cell c (search k has the same seed in every
    # round and for every α); cells never searched (unreachable, or cut by the time budget) take the
    # greedy-Q action, as α = 1 does
    acts: dict[int, np.ndarray] = {}
    state = {"stopped": False, "searches": 0}

    def stop_now() -> bool:
        if (cancelled is not None and cancelled()) or (
                time_budget_s is not None and time.perf_counter() - t0 > time_budget_s):
            state["stopped"] = True
        return state["stopped"]

    def run(c: int, n: int) -> None:
        """``n`` more searches at cell ``c``: the action every α takes after each of them."""
        have = acts[c].shape[1] if c in acts else 0
        g = np.array([search.search(TabularState(c, step0), step0, budget, _seed(seed, c, k, 3)).values
                      for k in range(have, have + n)])
        new = np.empty((len(grid), n), np.int64)
        for i, a in enumerate(grid):  # the planner's own mix and choice, on all n searches at once
            qa = qs[c] if a > 0 else None
            new[i] = choose(mix(qa, g, a), qa)
        acts[c] = new if c not in acts else np.concatenate([acts[c], new], axis=1)
        state["searches"] += n

    # p_go[c, a, c']: probability that (c, a) moves to c' and the episode goes on; the expected reward
    # of the move made at step t is r0 + r1 * (t + 1).
    p_go = np.zeros((n_cells, n_a, n_cells))
    ci, ai, _ = np.indices(tb.probs.shape)
    np.add.at(p_go, (ci, ai, tb.nxt), np.where(tb.done, 0.0, tb.probs))
    r0, r1 = (tb.probs * tb.rbase).sum(axis=-1), (tb.probs * tb.rstep).sum(axis=-1)
    end = min(model.max_steps, step0 + horizon)

    def induction(flat_pi: np.ndarray, keep: bool = False) -> tuple[np.ndarray, list[np.ndarray]]:
        """Backward induction over the steps left: each policy's expected undiscounted return from
        every cell at ``step0`` (and, with ``keep``, the values at every step, ``step0`` first)."""
        # per policy: the cell-to-cell matrix and the expected reward, the actions averaged out once
        m = np.einsum("rca,cad->rcd", flat_pi, p_go)
        b0, b1 = np.einsum("rca,ca->rc", flat_pi, r0), np.einsum("rca,ca->rc", flat_pi, r1)
        v = np.zeros((flat_pi.shape[0], n_cells, 1))
        kept = [v[..., 0]]
        for t in range(end - 1, step0 - 1, -1):
            v = (b0 + b1 * (t + 1))[..., None] + m @ v
            if keep:
                kept.append(v[..., 0])
        return v[..., 0], kept[::-1]

    def policies() -> np.ndarray:
        """π[i, j, c, a]: replicate j = 0 uses all searches, j = 1..G leaves group j-1 out (jackknife;
        search k of a cell is in group k mod G)."""
        counts = np.zeros((len(grid), n_cells, n_a))
        gcounts = np.zeros((len(grid), n_groups, n_cells, n_a))
        k_c, sizes = np.ones(n_cells), np.zeros((n_groups, n_cells))
        for c in range(n_cells):
            if c not in acts:
                counts[:, c, greedy[c]] = 1.0
                continue
            onehot = np.eye(n_a)[acts[c]]  # (α, K_c, A)
            counts[:, c] = onehot.sum(axis=1)
            k_c[c] = onehot.shape[1]
            for g in range(n_groups):
                gcounts[:, g, c] = onehot[:, g::n_groups].sum(axis=1)
                sizes[g, c] = len(range(g, onehot.shape[1], n_groups))
        full = counts / k_c[None, :, None]
        jack = (counts[:, None] - gcounts) / (k_c[None, None, :, None] - sizes[None, :, :, None])
        return np.concatenate([full[:, None], jack], axis=1)

    def jack_se(x: np.ndarray) -> np.ndarray:
        """The jackknife standard error of each row's estimate from its ``n_groups`` leave-out values."""
        return np.sqrt((n_groups - 1) / n_groups * ((x - x.mean(axis=1, keepdims=True)) ** 2).sum(axis=1))

    def influence(full: np.ndarray) -> np.ndarray:
        """H[i, c, a] = Σ_t occupancy_t(c) · Q_t(c, a) under α_i's policy: how its value moves with the
        probability of action a at cell c (the weights that spread an adaptive round's searches)."""
        _, vs = induction(full, keep=True)
        occ = np.zeros((len(grid), n_cells))
        occ[:, cell0] = 1.0
        m = np.einsum("rca,cad->rcd", full, p_go)
        h = np.zeros_like(full)
        for j, t in enumerate(range(step0, end)):
            q_t = (r0 + r1 * (t + 1))[None] + np.einsum("cad,rd->rca", p_go, vs[j + 1])
            h += occ[..., None] * q_t
            occ = np.einsum("rc,rcd->rd", occ, m)
        return h

    def explore() -> None:
        """Search (``k0`` times) every cell that some α reaches from the start and has not been searched."""
        seen, todo = {cell0}, [cell0]
        while todo:
            c = todo.pop(0)
            if c not in acts:
                if stop_now():
                    return
                run(c, k0)
            for n in _successors(tb, c, np.unique(acts[c])):  # the cells any α can reach next
                if n not in seen:
                    seen.add(n)
                    todo.append(n)

    need_search = any(a < 1.0 for a in grid)
    rounds, history = 0, []
    while True:
        rounds += 1
        if need_search:
            explore()
        if state["stopped"] and not acts:
            raise ParamError("time_budget_s", "the sweep was stopped before any cell was searched")
        pi = policies()
        vals = induction(pi.reshape(-1, n_cells, n_a))[0].reshape(pi.shape[:3])[:, :, cell0]
        est, jack = vals[:, 0], vals[:, 1:]
        best = _plateau_pick(grid, est)
        # paired with the leader: an α is settled once it cannot be more than ``tolerance`` better than
        # the leader (its paired difference's upper bound, TABLES_Z jackknife s.e. up, ≤ tolerance)
        unsettled = est - est[best] + TABLES_Z * jack_se(jack - jack[best]) > tolerance
        unsettled[best] = False
        history.append([a for i, a in enumerate(grid) if unsettled[i] or i == best])
        room = cap - state["searches"]
        if not adaptive or not need_search or not unsettled.any() or state["stopped"] or room < n_groups:
            break
        # Spread the next round (half the searches so far, in whole groups) where the open
        # comparisons are noisiest: Var(α − leader) ≈ Σ_c S_c² / K_c with S_c the spread of one search's
        # linearised effect (at least as if one search in K_c + 1 had taken the action that moves the
        # value most, so a cell whose searches all agreed is not left out); each group goes to the cell
        # where it lowers that sum most.
        h = influence(pi[:, 0])
        spread = np.zeros(n_cells)
        k_c = np.zeros(n_cells)
        for c, ac in acts.items():
            k_c[c] = ac.shape[1]
            for i in np.flatnonzero(unsettled):
                psi = h[i, c, ac[i]] - h[best, c, ac[best]]
                floor = (np.ptp(h[i, c]) + np.ptp(h[best, c])) / math.sqrt(ac.shape[1] + 1)
                spread[c] = max(spread[c], float(psi.std()), floor)
        units = min(room, max(n_groups, state["searches"] // 2)) // n_groups
        add = np.zeros(n_cells, np.int64)
        for _ in range(units):
            kk = k_c + add
            gain = np.where(kk > 0, spread ** 2 * n_groups / np.maximum(kk * (kk + n_groups), 1.0), -1.0)
            c = int(np.argmax(gain))
            if gain[c] <= 0.0:
                break
            add[c] += n_groups
        if not add.any():
            break
        for c in np.flatnonzero(add):
            for _ in range(int(add[c]) // n_groups):  # the time budget is checked between groups
                if stop_now():
                    break
                run(int(c), n_groups)
    se = jack_se(jack)
    close = est - est[best] + np.maximum(jack_se(jack - jack[best]), 1e-12) >= 0.0
    scores = {a: float(est[i]) for i, a in enumerate(grid)}
    most = max((ac.shape[1] for ac in acts.values()), default=0)
    return SweepResult(alpha=grid[best], scores=scores, stderr={a: float(se[i]) for i, a in enumerate(grid)},
                       episodes={a: most for a in grid}, iterations=iterations,
                       wall_s=time.perf_counter() - t0, rounds=rounds,
                       cancelled=bool(cancelled is not None and cancelled()), history=history,
                       searches=state["searches"], score="tables", cells=len(acts),
                       tied=[a for i, a in enumerate(grid) if close[i]], tie=bool(close.all()) and len(grid) > 1)


def _seed_free_from(search: Any, start: tuple[Any, int] | None, budget: Budget) -> bool:
    """Whether ``search`` gives its values for every cell at once (``exact_values``) and is seed-free
    from the sweep's start step on (the later steps are then too)."""
    return hasattr(search, "exact_values") and search.seed_free(0 if start is None else int(start[1]), budget)


def _q_at(q_fn: QFn | None, t: int, n_cells: int, n_actions: int) -> np.ndarray:
    """``[cell, action]``: the stale Q of every cell at step ``t`` (zeros without a Q source)."""
    from agent.models.tabular import TabularState

    if q_fn is None:
        return np.zeros((n_cells, n_actions))
    at = getattr(q_fn, "at_step", None)
    table = at(t) if at is not None else None  # a Q source that has them all at once
    if table is not None:
        return np.asarray(table, dtype=np.float64)
    return np.array([np.asarray(q_fn(TabularState(c, t)), dtype=np.float64) for c in range(n_cells)])


def exact_policy(alphas: np.ndarray, q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``[α, cell]``: the action of PA-MCTS with each α of ``alphas`` at every cell, from the stale ``q`` and
    the search values ``g`` (``[cell, action]``, every action tried): :func:`mixed_actions` for all at once."""
    mixed = alphas[:, None, None] * q[None] + (1.0 - alphas)[:, None, None] * g[None]
    mixed[alphas == 0.0] = g  # 0·q + 1·g is g itself
    mixed[alphas == 1.0] = q
    return mixed.argmax(axis=-1)


def _exact_sweep(search: Any, q_fn: QFn | None, grid: list[float], iterations: int, horizon: int,
                 start: tuple[Any, int] | None, ties: str, cancelled: Callable[[], bool] | None) -> SweepResult:
    """``select_alpha(score="tables")`` on a seed-free search: every α scored by the exact expected return
    of its PA-MCTS policy, step by step (see the module docstring)."""
    from agent.policies.optimal import policy_backup

    t0 = time.perf_counter()
    model = search.model
    tb = model.tables
    n_cells, n_a, _ = tb.probs.shape
    cell0, step0 = (tb.start, 0) if start is None else (int(start[0].cell), int(start[1]))
    alphas = np.asarray(grid, dtype=np.float64)
    tables = search.tables  # contiguous copies of the model's tables
    v, out = np.zeros((len(grid), n_cells)), np.zeros((len(grid), n_cells))  # each α's return from each cell
    for t in range(min(model.max_steps, step0 + horizon) - 1, step0 - 1, -1):
        acts = exact_policy(alphas, _q_at(q_fn, t, n_cells, n_a), search.exact_values(t))
        policy_backup(*tables, acts, t, v, out)
        v, out = out, v
    est = v[:, cell0]
    tied = [a for a, e in zip(grid, est.tolist(), strict=True) if e >= est.max() - EXACT_TIE]
    return SweepResult(alpha=min(tied) if ties == "smallest" else max(tied),
                       scores={a: float(e) for a, e in zip(grid, est, strict=True)}, stderr=dict.fromkeys(grid, 0.0),
                       episodes=dict.fromkeys(grid, 0), iterations=iterations, wall_s=time.perf_counter() - t0,
                       rounds=1, cancelled=bool(cancelled is not None and cancelled()), history=[list(grid)],
                       score="exact", cells=n_cells, tied=tied, tie=len(tied) == len(grid) > 1)


#: The options of :func:`select_alpha` a caller may give; the others are its own.
SWEEP_KEYS = ("grid", "iterations", "episodes", "horizon", "time_budget_s", "halving", "racing", "max_episodes",
              "score", "searches", "tolerance", "ties")


def sweep_options(preset: Any, given: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """:func:`select_alpha`'s options: those ``given`` (None values are left out), then the ``preset``'s
    (:class:`agent.envs.Preset`: grid, iterations, episodes, horizon, score, ties); the rest are its defaults.
    The one place where a preset fills in a sweep's options (:func:`select_alpha` calls it)."""
    given = {k: v for k, v in (given or {}).items() if v is not None}
    from_preset = {"grid": preset.sweep_grid, "iterations": preset.sweep_iterations,
                   "episodes": preset.sweep_episodes, "horizon": preset.sweep_horizon, "score": preset.sweep_score,
                   "ties": preset.sweep_ties}
    return {**{k: v for k, v in from_preset.items() if v is not None}, **given}


def _preset_of(model: Any, preset: str) -> Any:
    """The preset named ``preset`` of the registered environment ``model`` belongs to (None: not registered)."""
    from agent.envs import get, names

    name = getattr(model, "name", None)
    return get(name).preset(preset) if name in names() else None


def select_alpha(search: Any, q_fn: QFn, *, grid: Sequence[float] | None = None, iterations: int | None = None,
                 episodes: int | None = None, horizon: int | None = None, time_budget_s: float | None = None,
                 seed: int = 0, halving: bool = True, start: tuple[Any, int] | None = None,
                 cancelled: Callable[[], bool] | None = None, share: bool = True,
                 racing: float | None = None, max_episodes: int = DEFAULT_MAX_EPISODES,
                 score: str | None = None, searches: int | None = None,
                 tolerance: float = DEFAULT_TOLERANCE, preset: str = "best", ties: str | None = None) -> SweepResult:
    """Sweep α over ``grid`` with PA-MCTS at ``iterations`` per decision on ``search``'s model.

    ``grid``, ``iterations``, ``episodes``, ``horizon``, ``score`` and ``ties`` left None come from the
    ``preset`` of the environment the model is registered as (:func:`sweep_options`), else
    :data:`DEFAULT_GRID`, :data:`SWEEP_ITERATIONS`, 8 episodes, a 200-step horizon, the ``"episodes"`` score
    and the ``"best"`` tie rule (see the module docstring).

    ``episodes`` are played per survivor per round (survivors keep all their episodes),
    ``horizon`` caps each simulated episode (the model's step limit ends it in any case), ``time_budget_s``
    stops the sweep early (the best α so far is returned), ``start`` plays every episode from a given
    ``(state, t)`` instead of the start state, and ``cancelled()`` is polled between episodes (a newer
    change cancels a running sweep).
    ``share=False`` runs a search for every decision of every α (the same numbers, slower: a baseline).
    ``racing=z`` prunes by paired z-tests instead of halving (see the module docstring), playing at
    most ``max_episodes`` episodes per α. ``score="tables"`` scores every α exactly on the model's
    tables instead of playing episodes (tabular models; ``"auto"``: tables where the model has them,
    episodes elsewhere), from ``searches`` searches per reachable cell, or (None) from adaptive rounds
    that stop once no α can be more than ``tolerance`` better than the leader; see the module docstring.
    """
    given = {"grid": grid, "iterations": iterations, "episodes": episodes, "horizon": horizon, "score": score,
             "ties": ties}
    chosen = _preset_of(search.model, preset)
    filled = sweep_options(chosen, given) if chosen is not None else {k: v for k, v in given.items() if v is not None}
    grid = sorted({float(a) for a in filled.get("grid", DEFAULT_GRID)})
    iterations = int(filled.get("iterations", SWEEP_ITERATIONS))
    episodes, horizon = int(filled.get("episodes", 8)), int(filled.get("horizon", 200))
    score = str(filled.get("score", "episodes"))
    ties = str(filled.get("ties", "best"))
    if ties not in TIE_RULES:
        raise ParamError("ties", f"{ties!r}; accepted: {', '.join(TIE_RULES)}")
    if not grid or any(not 0.0 <= a <= 1.0 for a in grid):
        raise ParamError("grid", "α values must lie in [0, 1]")
    if iterations < 1:
        raise ParamError("iterations", f"{iterations!r} is outside the accepted range [1, inf)")
    if episodes < 1 or horizon < 1:
        raise ParamError("episodes" if episodes < 1 else "horizon", "must be ≥ 1")
    check_racing(racing, episodes, max_episodes)
    score = check_score(score, hasattr(search.model, "tables"), racing, searches, tolerance,
                        has_margin=hasattr(search.model, "margin"))
    if getattr(search, "reuse", False):  # the planner keeps its graph between decisions; a sweep searches afresh
        search = search.fresh()
    if score in ("tables", "exact") and _seed_free_from(search, start, Budget(iterations=iterations)):
        return _exact_sweep(search, q_fn, grid, iterations, horizon, start, ties, cancelled)
    if score == "exact":  # a search that is not seed-free: its policy is known only where it plays
        score = "episodes"
    if score == "tables":
        return _tables_sweep(search, q_fn, grid, iterations, searches, horizon, time_budget_s, seed, start,
                             cancelled, tolerance)
    if racing is not None and not halving:
        raise ParamError("racing", "prunes instead of halving: it cannot be combined with halving=False (--no-halving)")
    t0 = time.perf_counter()
    budget = Budget(iterations=iterations)
    planners = {a: Planner(search, q_fn if a > 0 else None, a) for a in grid}
    returns: dict[float, list[float]] = {a: [] for a in grid}
    alive, n_target, rounds, stop = list(grid), episodes, 0, False
    history, counts = [], [0, 0]  # searches run, decisions that reused another α's or episode's search
    memo: dict = {}

    def play_round(i: int) -> None:
        """Episode ``i`` for every survivor: all at once, or (``share=False``) one α after another."""
        if share:
            got, ran, reused = play_together(search, q_fn, alive, i, seed, horizon, budget, start, score == "margin",
                                              memo)
            counts[0] += ran
            counts[1] += reused
        else:
            got = {a: play(planners[a], i, seed, horizon, budget, start, margin=score == "margin") for a in alive}
        for a in alive:
            returns[a].append(got[a])

    while not stop:
        rounds += 1
        history.append(list(alive))
        for i in range(len(returns[alive[0]]), n_target):  # play the new episodes for every survivor
            if (cancelled is not None and cancelled()) or (
                    time_budget_s is not None and time.perf_counter() - t0 > time_budget_s):
                stop = True
                break
            play_round(i)
        if stop:
            break
        if racing is not None:
            alive = not_worse(alive, returns, racing)
            if len(alive) == 1 or n_target >= max_episodes:
                break
            n_target = min(2 * n_target, max_episodes)
            continue
        if not halving or len(alive) <= 2:
            break
        alive = _halved(alive, returns, ties)
        n_target += episodes
    scored = {a: r for a, r in returns.items() if r}
    if not scored:
        raise ParamError("time_budget_s", "the sweep was stopped before any episode finished")
    final = [a for a in alive if a in scored] or list(scored)
    if ties == "smallest":
        best = not_worse(final, scored)[0]
    else:  # the best survivor on the episodes all survivors share (a cut round leaves them uneven)
        n_common = min(len(scored[a]) for a in final)
        best = max(final, key=lambda a: (np.mean(scored[a][:n_common]), a))
    tied = not_worse(list(scored), scored)  # on the episodes every α played
    means = {a: float(np.mean(r)) for a, r in scored.items()}
    ses = {a: float(np.std(r, ddof=1) / math.sqrt(len(r))) if len(r) > 1 else float("nan") for a, r in scored.items()}
    return SweepResult(alpha=best, scores=means, stderr=ses, episodes={a: len(r) for a, r in scored.items()},
                       iterations=iterations, wall_s=time.perf_counter() - t0, rounds=rounds,
                       cancelled=bool(cancelled is not None and cancelled()), history=history,
                       searches=counts[0], shared=counts[1], score=score, tied=tied,
                       tie=len(tied) == len(scored) > 1)


def _halved(alive: list[float], returns: dict[float, list[float]], ties: str) -> list[float]:
    """The better half of ``alive`` (at least two), in increasing order. ``ties="best"``: by mean return, the
    larger of two equal α kept. ``"smallest"``: the smallest α is always kept (the one the sweep falls back
    to where it cannot tell α apart) and the rest by mean, the smaller of two equal α kept."""
    keep = max(2, math.ceil(len(alive) / 2))
    if ties == "smallest":
        anchor, rest = alive[0], sorted(alive[1:], key=lambda a: (-np.mean(returns[a]), a))
        return sorted([anchor] + rest[: keep - 1])
    return sorted(sorted(alive, key=lambda a: (-np.mean(returns[a]), -a))[:keep])


def not_worse(alphas: list[float], returns: dict[float, list[float]], z: float = 1.0) -> list[float]:
    """The α of ``alphas`` that are not clearly worse than the best of them, in increasing order: the mean
    of the paired differences to the best (on the episodes they all played, common random numbers) is
    less than ``z`` standard errors below zero. With one episode each, none is clearly worse."""
    n = min(len(returns[a]) for a in alphas)
    r = {a: np.asarray(returns[a][:n], dtype=np.float64) for a in alphas}
    best = max(alphas, key=lambda a: (r[a].mean(), -a))
    keep = []
    for a in alphas:
        d = r[a] - r[best]
        se = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
        if a == best or d.mean() + z * max(se, 1e-12) >= 0.0:
            keep.append(a)
    return sorted(keep)
