"""PA-MCTS: ``argmax_a α·Q(s,a) + (1-α)·Ḡ(s,a)`` at the root, outside the tree.

α = 0 is plain MCTS (argmax Ḡ), α = 1 is greedy on Q (no search is run). The mix is a small
function so that other combinations can be swapped in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.models.base import ParamError
from agent.search.types import Budget, SearchResult, now

QFn = Callable[[Any], np.ndarray]
MixFn = Callable[[np.ndarray | None, np.ndarray, float], np.ndarray]


def mix(q: np.ndarray | None, g: np.ndarray, alpha: float) -> np.ndarray:
    """Scores ``α·Q + (1-α)·Ḡ``; actions the search never tried score -inf (unless α = 1)."""
    if q is None or alpha == 0.0:
        return np.where(np.isnan(g), -np.inf, g)
    if alpha == 1.0:
        return np.asarray(q, dtype=np.float64)
    return np.where(np.isnan(g), -np.inf, alpha * np.asarray(q) + (1.0 - alpha) * g)


def choose(scores: np.ndarray, q: np.ndarray | None) -> np.ndarray | int:
    """The action of each row of ``scores`` (argmax over the last axis, first on ties); a row with no
    finite score — the search had nothing — falls back to argmax Q, or action 0 without a Q source."""
    if scores.ndim == 1:
        return choose_one(scores, q)[0]
    acts = np.argmax(scores, axis=-1)
    empty = ~np.isfinite(scores).any(axis=-1)
    return np.where(empty, int(np.argmax(q)) if q is not None else 0, acts)


def choose_one(scores: np.ndarray, q: np.ndarray | None) -> tuple[int, bool]:
    """:func:`choose` for one decision, and whether it fell back (no finite score). It works on a list:
    numpy's calls cost more than the few actions they would compare."""
    s = scores.tolist()
    if not any(math.isfinite(v) for v in s):
        return (int(np.argmax(q)) if q is not None else 0), True
    return first_max(s), False


def first_max(values: list[float]) -> int:
    """``np.argmax`` of a list: the index of the first largest value, or of the first NaN."""
    best = 0
    for i, v in enumerate(values):
        if v != v:
            return i
        if v > values[best]:
            best = i
    return best


@dataclass
class Decision:
    """One decision: the action and everything that explains it. Over a box action (:mod:`agent.search.continuous`)
    the action is an array, and ``q``, ``g`` and ``visits`` are over the ``candidates`` the search valued."""

    action: int | np.ndarray
    alpha: float
    q: np.ndarray | None
    g: np.ndarray
    visits: np.ndarray
    iterations: int
    decision_ms: float
    deadline_met: bool
    fallback: bool  # True when the search had nothing and the greedy-Q (or first) action was taken
    model_steps: int = 0
    guarded: bool = False  # True when the search's guard replaced the mix's action (SearchConfig.guard)
    candidates: np.ndarray | None = None  # a box action's candidates, a row each


def check_alpha(alpha: float) -> float:
    a = float(alpha)
    if not 0.0 <= a <= 1.0:
        raise ParamError("alpha", f"{alpha!r} is outside the accepted range [0, 1]")
    return a


def takes_value(search: Any) -> bool:
    """Whether ``search`` values its leaves or rollouts by the stale Q (a compiled model's
    ``leaf="bootstrap"``): PA-MCTS then gives it the stale Q at every α, α = 0 included, so that Ḡ means
    the same whatever the mix."""
    return bool(getattr(search, "takes_value", False))


def bind_value(search: Any, q_fn: Any) -> None:
    """Give ``q_fn`` to a search that takes the stale Q (:func:`takes_value`); others are left as they are."""
    if q_fn is not None and takes_value(search):
        search.bind_value(q_fn)


class Planner:
    """Decides with PA-MCTS on one model: a search, an optional Q source and α.

    ``search`` is any object with ``search(state, t, budget, seed, deadline) -> SearchResult``.
    ``iteration_cap``: a budget of milliseconds alone also stops the search after this many
    iterations (the preset's, :attr:`agent.envs.Preset.iteration_cap`).
    """

    def __init__(self, search: Any, q_fn: QFn | None = None, alpha: float = 0.0,
                 mix_fn: MixFn = mix, iteration_cap: int | None = None) -> None:
        if iteration_cap is not None and iteration_cap < 1:
            raise ParamError("iteration_cap", f"{iteration_cap!r}; accepted: an integer of at least 1, or None")
        self.iteration_cap = iteration_cap
        self.search = search
        self.q_fn = q_fn
        self.alpha = check_alpha(alpha)
        if self.alpha > 0 and q_fn is None:
            raise ParamError("alpha", "alpha > 0 needs a Q source")
        self.mix_fn = mix_fn
        bind_value(search, q_fn)

    @property
    def model(self) -> Any:
        """The model the search plans on."""
        return self.search.model

    @property
    def n_actions(self) -> int:
        return self.search.model.n_actions

    def decide(self, state: Any, t: int, budget: Budget, seed: int) -> Decision:
        """Plan from ``state`` (episode step ``t``) within ``budget``; always returns an action."""
        start = now()
        deadline = budget.deadline(start)
        guard = self.alpha < 1.0 and (getattr(self.search, "guards", False) if self.q_fn is not None
                                      else getattr(self.search, "retains", False))
        if guard:
            deadline -= self.search.guard_s
        if self.iteration_cap is not None and budget.iterations is None:
            budget = Budget(iterations=self.iteration_cap, ms=budget.ms)
        q = np.asarray(self.q_fn(state), dtype=np.float64) if self.q_fn is not None else None
        n_a = self.n_actions
        if self.alpha == 1.0:
            res = SearchResult(np.zeros(n_a, np.int64), np.full(n_a, np.nan), 0, 0.0)
        else:
            res = self.search.search(state, t, budget, seed, deadline=deadline)
        scores = self.mix_fn(q, res.values, self.alpha)
        action, fallback = choose_one(scores, q)
        guarded = False
        if guard and not fallback:
            keep = self.search.guard_action if self.q_fn is not None else self.search.retained_action
            chosen = keep(state, t, action)
            action, guarded = chosen, chosen != action
        elapsed = (now() - start) * 1e3
        met = budget.ms is None or elapsed <= budget.ms
        return Decision(action, self.alpha, q, res.values, res.visits, res.iterations, elapsed, met, fallback,
                        res.model_steps, guarded)


# -- a box action ---------------------------------------------------------------------------------------


class Candidates:
    """The root's candidate actions at one observation, shape ``(n, act_dim)`` a batch: index 0 the policy's mean
    action, odd indices draws from its distribution, even ones uniform draws from the action box. Each kind draws
    from its own stream in index order, so the first ``n`` candidates are the same however they are batched: a
    larger budget values a superset."""

    def __init__(self, policy: Any, obs: np.ndarray, seed: int) -> None:
        self.policy = policy
        self.mean, self.std = policy.gaussian(obs)
        self.drawn, self.box = (np.random.default_rng([seed, k]) for k in (0, 1))
        self.given = 0

    def next(self, n: int) -> np.ndarray:
        """The next ``n`` candidates."""
        k = np.arange(self.given, self.given + n)
        out = np.empty((n, self.policy.act_dim))
        odd, even = (k % 2 == 1), (k % 2 == 0) & (k > 0)
        noise = self.drawn.standard_normal((int(odd.sum()), self.mean.shape[0]))
        out[odd] = self.policy.squash(self.mean + self.std * noise)
        out[even] = self.box.uniform(self.policy.low, self.policy.high, (int(even.sum()), self.policy.act_dim))
        out[k == 0] = self.policy.squash(self.mean)
        self.given += n
        return out


def planner_for(search: Any, q_fn: Any, alpha: float, iteration_cap: int | None = None) -> Any:
    """PA-MCTS on ``search`` mixing ``q_fn`` at ``alpha``: a :class:`ContinuousPAMCTS` over a box action
    (``search.box``: ``q_fn`` is its stale policy), else a :class:`Planner`."""
    if getattr(search, "box", False):
        return ContinuousPAMCTS(search, q_fn, alpha)
    return Planner(search, q_fn, alpha, iteration_cap=iteration_cap)


class ContinuousPAMCTS:
    """PA-MCTS over a box action: the candidates of :class:`Candidates` valued by a box search
    (:class:`agent.search.continuous.ContinuousSearch`, :class:`agent.search.batched.BatchedSearch`), the action
    ``argmax α·Q_stale + (1 − α)·Ḡ`` among them; α = 1 is the stale policy's own mean action (no search runs), α = 0
    the search alone. ``policy``: a stale :class:`agent.policies.sb3.SACPolicy` (its critic is ``Q_stale``) or
    :class:`agent.policies.ppo.PPOPolicy` (``Q_stale = r + γ·V_stale(s')``). The same ``decide(state, t, budget,
    seed)`` as :class:`Planner`, so evaluate, the α sweep and the online agent drive it as they drive a planner; its
    :class:`Decision` holds the action as an array, and ``q``/``g`` over the candidates."""

    def __init__(self, search: Any, policy: Any, alpha: float = 0.5) -> None:
        if not 0.0 <= alpha <= 1.0:
            raise ParamError("alpha", f"{alpha!r} is outside the accepted range [0, 1]")
        if policy is None:
            raise ParamError("q", "continuous PA-MCTS needs the stale policy (its actor rolls out, its critic "
                                  "bootstraps)")
        if policy.act_dim != search.model.act_dim:
            raise ParamError("checkpoint", f"the stale policy acts in {policy.act_dim} dimensions, "
                                           f"{search.model.name} in {search.model.act_dim}")
        if policy.obs_dim != search.obs_dim:
            raise ParamError("checkpoint", f"the stale policy reads {policy.obs_dim} observations, "
                                           f"{search.model.name} gives {search.obs_dim}")
        self.search, self.policy, self.q_fn, self.alpha = search, policy, policy, float(alpha)
        self.iteration_cap: int | None = None
        self.search.values(search.model.initial(None), np.array([policy.low]), policy)  # compiles the rollouts

    @property
    def model(self) -> Any:
        return self.search.model

    def decide(self, state: np.ndarray, t: int, budget: Budget, seed: int) -> Decision:
        """The mixed argmax over the candidates valued within ``budget`` (its iterations count candidates; under
        milliseconds alone, at most ``2**20``), at least one."""
        start = now()
        deadline = budget.deadline(start)
        s = np.asarray(state, dtype=np.float64)
        obs = self.search.observe(s)
        if self.alpha == 1.0:
            action = self.policy.mean_action(obs)
            return _decision(action, np.zeros((0, len(action))), np.zeros(0), np.zeros(0), 1.0, 0, start, budget)
        pool = Candidates(self.policy, obs, seed)
        cap = budget.iterations if budget.iterations is not None else 1 << 20
        chunk = min(cap, self.search.config.chunk) if budget.ms is not None else cap
        # under a deadline a quarter chunk first, to learn the pace of a candidate
        cands, qs, gs, steps, n = [], [], [], 0, max(1, chunk // 4) if budget.ms is not None else chunk
        while n > 0:
            batch = pool.next(n)
            g, q, k = self.search.values(s, batch, self.policy, self.search.model.max_steps - t)
            cands.append(batch)
            gs.append(g)
            qs.append(q)
            steps += k
            n = self._next_batch(pool.given, cap, chunk, start, deadline)
        c, q, g = np.concatenate(cands), np.concatenate(qs), np.concatenate(gs)
        best = int(np.argmax(self.alpha * q + (1.0 - self.alpha) * g))
        return _decision(c[best].copy(), c, q, g, self.alpha, steps, start, budget)

    @staticmethod
    def _next_batch(given: int, cap: int, chunk: int, start: float, deadline: float) -> int:
        """How many candidates to value next: up to ``chunk`` and the budget's ``cap``, and under a deadline no more
        than the time left allows at the pace so far (0: the decision is made)."""
        clock = now()
        if given >= cap or clock >= deadline:
            return 0
        if deadline == float("inf"):
            return min(chunk, cap - given)
        pace = (clock - start) / given
        return min(chunk, cap - given, int((deadline - clock) / pace))


def _decision(action: np.ndarray, cands: np.ndarray, q: np.ndarray, g: np.ndarray, alpha: float, steps: int,
              start: float, budget: Budget) -> Decision:
    elapsed = (now() - start) * 1e3
    return Decision(action, alpha, q, g, np.ones(len(cands), np.int64), len(cands), elapsed,
                    budget.ms is None or elapsed <= budget.ms, False, steps, candidates=cands)
