"""Simulated sweep episodes: every α played at once on the model with common random numbers, and the two
ways of pruning α between rounds (:class:`Halving`, :class:`Racing`)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.alpha.config import SweepConfig, SweepResult
from agent.models import ParamError
from agent.pamcts import Planner, QFn, bind_value, first_max, planner_for, takes_value
from agent.search.types import Budget, now


def crn_seed(*xs: int) -> int:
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
    rng = np.random.default_rng(crn_seed(seed, episode, 2))
    if start is None:
        state, t = model.initial(np.random.default_rng(crn_seed(seed, episode))), 0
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
            acts = _actions(search, q_fn, b, budget, crn_seed(seed, episode, k, 1), memo, counts)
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
    rng = np.random.default_rng(crn_seed(seed, episode, 2))
    if start is None:
        state, t = model.initial(np.random.default_rng(crn_seed(seed, episode))), 0
    else:
        state, t = start
    total = 0.0
    for k in range(horizon):
        if t >= model.max_steps:
            break
        d = planner.decide(state, t, budget, crn_seed(seed, episode, k, 1))
        state, r, term = model.step(state, d.action, rng)
        total += r * model.margin(state) if margin else r
        t += 1
        if term:
            break
    return total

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


class Halving:
    """Successive halving: after each round the better half of the survivors goes on (at least two), and
    every survivor plays ``episodes`` more; the sweep ends with two survivors (``ties``: :func:`_halved`)."""

    def __init__(self, episodes: int, ties: str) -> None:
        self.episodes, self.ties = episodes, ties

    def next_round(self, alive: list[float], returns: dict[float, list[float]],
                   n_target: int) -> tuple[list[float], int | None]:
        """The survivors, and the episodes each plays by the end of the next round (None: the sweep is over)."""
        if len(alive) <= 2:
            return alive, None
        return _halved(alive, returns, self.ties), n_target + self.episodes


class Racing:
    """Racing: α clearly worse than the leader (:func:`not_worse` at ``z``) drop out after each round, and the
    survivors double their episodes, until one is left or they reach ``max_episodes``."""

    def __init__(self, z: float, max_episodes: int) -> None:
        self.z, self.max_episodes = z, max_episodes

    def next_round(self, alive: list[float], returns: dict[float, list[float]],
                   n_target: int) -> tuple[list[float], int | None]:
        """The survivors, and the episodes each plays by the end of the next round (None: the sweep is over)."""
        alive = not_worse(alive, returns, self.z)
        if len(alive) == 1 or n_target >= self.max_episodes:
            return alive, None
        return alive, min(2 * n_target, self.max_episodes)


class OneRound:
    """No pruning: every α plays one round of episodes (``halving=False``)."""

    def next_round(self, alive: list[float], returns: dict[float, list[float]],
                   n_target: int) -> tuple[list[float], int | None]:
        """Every α as it is; the sweep is over."""
        return alive, None


def _planner(search: Any, q_fn: QFn | None, alpha: float) -> Any:
    """The planner of ``alpha`` on ``search`` (:func:`agent.pamcts.planner_for`; the stale Q only where it is used)."""
    return planner_for(search, q_fn if alpha > 0 or takes_value(search) else None, alpha)


def pruning(config: SweepConfig) -> Halving | Racing | OneRound:
    """The rule that prunes α between ``config``'s rounds."""
    if config.racing is not None:
        return Racing(config.racing, config.max_episodes)
    return Halving(config.episodes, config.ties) if config.halving else OneRound()


class EpisodeSweep:
    """α scored by simulated episodes on the model (``score`` ``"episodes"`` or ``"margin"``), in rounds pruned
    by :func:`pruning`; common random numbers across α (see the package docstring)."""

    def __init__(self, search: Any, q_fn: QFn | None, config: SweepConfig, seed: int = 0,
                 start: tuple[Any, int] | None = None, cancelled: Callable[[], bool] | None = None) -> None:
        self.search, self.q_fn, self.config = search, q_fn, config
        self.seed, self.start, self.cancelled = seed, start, cancelled
        self.budget = Budget(iterations=config.iterations)
        self.returns: dict[float, list[float]] = {a: [] for a in config.grid}
        self.searches = self.shared = 0
        self.memo: dict = {}
        # one α after another (share=False, the baseline) needs a planner per α; shared episodes need none. A search
        # that makes its own planner (a box action's: each α values candidates of its own) cannot be shared.
        bind_value(search, q_fn)  # a search that values its leaves by the stale Q does so at every α
        self.share = config.share and not getattr(search, "box", False)
        self.planners = ({} if self.share else {a: _planner(search, q_fn, a) for a in config.grid})
        self.t0 = time.perf_counter()

    def _stopped(self) -> bool:
        limit = self.config.time_budget_s
        return bool((self.cancelled is not None and self.cancelled())
                    or (limit is not None and time.perf_counter() - self.t0 > limit))

    def play_round(self, i: int, alive: list[float]) -> None:
        """Episode ``i`` for every survivor: all at once, or (``share=False``) one α after another."""
        margin = self.config.score == "margin"
        if self.share:
            got, ran, reused = play_together(self.search, self.q_fn, alive, i, self.seed, self.config.horizon,
                                              self.budget, self.start, margin, self.memo)
            self.searches += ran
            self.shared += reused
        else:
            got = {a: play(self.planners[a], i, self.seed, self.config.horizon, self.budget, self.start,
                           margin=margin) for a in alive}
        for a in alive:
            self.returns[a].append(got[a])

    def run(self) -> SweepResult:
        """Play the rounds and pick α (the tie rule of the config)."""
        rule = pruning(self.config)
        alive, n_target, rounds, history = list(self.config.grid), self.config.episodes, 0, []
        while True:
            rounds += 1
            history.append(list(alive))
            stop = False
            for i in range(len(self.returns[alive[0]]), n_target):  # the new episodes for every survivor
                if self._stopped():
                    stop = True
                    break
                self.play_round(i, alive)
            if stop:
                break
            alive, target = rule.next_round(alive, self.returns, n_target)
            if target is None:
                break
            n_target = target
        return self._result(alive, rounds, history)

    def _result(self, alive: list[float], rounds: int, history: list[list[float]]) -> SweepResult:
        scored = {a: r for a, r in self.returns.items() if r}
        if not scored:
            raise ParamError("time_budget_s", "the sweep was stopped before any episode finished")
        final = [a for a in alive if a in scored] or list(scored)
        if self.config.ties == "smallest":
            best = not_worse(final, scored)[0]
        else:  # the best survivor on the episodes all survivors share (a cut round leaves them uneven)
            n_common = min(len(scored[a]) for a in final)
            best = max(final, key=lambda a: (np.mean(scored[a][:n_common]), a))
        tied = not_worse(list(scored), scored)  # on the episodes every α played
        means = {a: float(np.mean(r)) for a, r in scored.items()}
        ses = {a: float(np.std(r, ddof=1) / math.sqrt(len(r))) if len(r) > 1 else float("nan")
               for a, r in scored.items()}
        return SweepResult(alpha=best, scores=means, stderr=ses, episodes={a: len(r) for a, r in scored.items()},
                           iterations=self.config.iterations, wall_s=time.perf_counter() - self.t0, rounds=rounds,
                           cancelled=bool(self.cancelled is not None and self.cancelled()), history=history,
                           searches=self.searches, shared=self.shared, score=self.config.score, tied=tied,
                           tie=len(tied) == len(scored) > 1)
