"""PA-MCTS for a continuous action: candidate actions at the root from the stale policy, each valued by a rollout.

At the root the candidates are the stale policy's mean action, then, alternately, a draw from its distribution
and a uniform draw from the action box (:class:`Candidates`): the set widens by one with every iteration, so a
larger budget searches more actions. On a deterministic model one rollout values a candidate exactly:
``Ḡ(s, a)`` is the reward of ``a``, then ``depth − 1`` steps following the stale policy's mean action, then
``γ^depth · Q_stale(s_d, π(s_d))`` (:func:`candidate_values`). ``Q_stale(s, a)`` is the stale critic. Both are
the infinite-horizon discounted return the critic was trained on (SB3 bootstraps through a time limit), at its
γ, so α weighs two estimates of one quantity. The decision is ``argmax α·Q_stale + (1 − α)·Ḡ`` over the
candidates, as :mod:`agent.pamcts` mixes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from agent.models import ParamError
from agent.search.mlp import mlp_into
from agent.search.types import Budget, now


@njit(inline="always")
def _act(obs, a_flat, a_sizes, low, high, sa, sb, out):  # pragma: no cover (compiled)
    """The stale policy's mean action at ``obs`` into ``out`` (env units)."""
    pre = mlp_into(obs, a_flat, a_sizes, sa, sb)
    for i in range(out.shape[0]):
        out[i] = low[i] + 0.5 * (np.tanh(pre[i]) + 1.0) * (high[i] - low[i])


@njit(inline="always")
def _critic(obs, action, q_flat, q_sizes, low, high, qin, sa, sb):  # pragma: no cover (compiled)
    """``Q_stale(obs, action)``: the critic on the observation and the action squashed to [−1, 1]."""
    n = obs.shape[0]
    for i in range(n):
        qin[i] = obs[i]
    for i in range(action.shape[0]):
        qin[n + i] = 2.0 * (action[i] - low[i]) / (high[i] - low[i]) - 1.0
    return mlp_into(qin, q_flat, q_sizes, sa, sb)[0]


@njit(nogil=True)
def candidate_values(step, observe, fp, s, cands, depth, gamma, a_flat, a_sizes, q_flat, q_sizes, low, high,
                     g_out, q_out):  # pragma: no cover (compiled)
    """For each row ``a`` of ``cands``: ``q_out`` the stale critic's ``Q(s, a)``, ``g_out`` the return of ``a`` then
    ``depth − 1`` steps of the stale policy's mean action on the model, bootstrapped by the critic at its end.
    Returns the model steps taken."""
    obs_dim = a_sizes[0]
    width = max(a_sizes.max(), q_sizes.max())
    sa, sb = np.empty(width), np.empty(width)
    obs, qin = np.empty(obs_dim), np.empty(obs_dim + cands.shape[1])
    u = np.empty(cands.shape[1])
    buf_a, buf_b = np.empty(s.shape[0]), np.empty(s.shape[0])
    observe(s, obs)
    steps = 0
    for k in range(cands.shape[0]):
        q_out[k] = _critic(obs, cands[k], q_flat, q_sizes, low, high, qin, sa, sb)
        cur, nxt = buf_a, buf_b
        g = step(fp, s, cands[k], cur)
        disc = gamma
        for _ in range(depth - 1):
            observe(cur, obs)
            _act(obs, a_flat, a_sizes, low, high, sa, sb, u)
            g += disc * step(fp, cur, u, nxt)
            disc *= gamma
            cur, nxt = nxt, cur
        observe(cur, obs)
        _act(obs, a_flat, a_sizes, low, high, sa, sb, u)
        g_out[k] = g + disc * _critic(obs, u, q_flat, q_sizes, low, high, qin, sa, sb)
        steps += depth
        observe(s, obs)
    return steps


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
        out[odd] = self.policy.unsquash(np.tanh(self.mean + self.std * noise))
        out[even] = self.box.uniform(self.policy.low, self.policy.high, (int(even.sum()), self.policy.act_dim))
        out[k == 0] = self.policy.unsquash(np.tanh(self.mean))
        self.given += n
        return out


@dataclass(frozen=True)
class ContinuousConfig:
    """``depth``: steps a candidate's rollout takes (its action, then the stale policy's) before the critic values
    where it got; ``chunk``: candidates valued between two looks at the clock under a time budget."""

    depth: int = 10
    chunk: int = 16

    def __post_init__(self) -> None:
        if not 1 <= self.depth <= 10_000:
            raise ParamError("depth", f"{self.depth!r} is outside the accepted range [1, 10000]")
        if not 1 <= self.chunk <= 100_000:
            raise ParamError("chunk", f"{self.chunk!r} is outside the accepted range [1, 100000]")


@dataclass(frozen=True)
class ContinuousDecision:
    """One decision: the action, the candidates, their ``Q_stale`` and ``Ḡ``, α, and the cost."""

    action: np.ndarray
    candidates: np.ndarray
    q: np.ndarray
    g: np.ndarray
    alpha: float
    model_steps: int
    ms: float


class ContinuousPAMCTS:
    """PA-MCTS over a continuous action on a deterministic compiled model (``step(fp, s, action, out) -> reward``,
    ``observe(s, out)``: the policy's observation) at params ``fp``, with a stale SAC policy
    (:class:`agent.policies.sb3.SACPolicy`). α = 0.5 and rollouts of 10 steps measured best on Pendulum's tuning
    seed (docs/continuous.md)."""

    def __init__(self, step: Any, observe: Any, fp: np.ndarray, policy: Any, alpha: float = 0.5,
                 config: ContinuousConfig | None = None) -> None:
        if not 0.0 <= alpha <= 1.0:
            raise ParamError("alpha", f"{alpha!r} is outside the accepted range [0, 1]")
        self.step, self.observe, self.fp = step, observe, np.asarray(fp, dtype=np.float64)
        self.policy, self.alpha, self.config = policy, float(alpha), config or ContinuousConfig()
        self._obs = np.empty(policy.obs_dim)

    def decide(self, state: np.ndarray, budget: Budget, seed: int) -> ContinuousDecision:
        """The mixed argmax over the candidates valued within ``budget`` (its iterations count candidates; under
        milliseconds alone, at most ``2**20``), at least one."""
        start = now()
        deadline = budget.deadline(start)
        s = np.asarray(state, dtype=np.float64)
        self.observe(s, self._obs)
        pool = Candidates(self.policy, self._obs, seed)
        cap = budget.iterations if budget.iterations is not None else 1 << 20
        chunk = min(cap, self.config.chunk) if budget.ms is not None else cap
        cands, qs, gs, steps = [], [], [], 0
        while pool.given < cap:
            batch = pool.next(min(chunk, cap - pool.given))
            g, q = np.empty(len(batch)), np.empty(len(batch))
            steps += candidate_values(self.step, self.observe, self.fp, s, batch, self.config.depth,
                                      self.policy.gamma, *self.policy.actor, *self.policy.critic, self.policy.low,
                                      self.policy.high, g, q)
            cands.append(batch)
            gs.append(g)
            qs.append(q)
            if now() >= deadline:
                break
        c, q, g = np.concatenate(cands), np.concatenate(qs), np.concatenate(gs)
        best = int(np.argmax(self.alpha * q + (1.0 - self.alpha) * g))
        return ContinuousDecision(c[best].copy(), c, q, g, self.alpha, steps, (now() - start) * 1e3)


__all__ = ["Candidates", "ContinuousConfig", "ContinuousDecision", "ContinuousPAMCTS", "candidate_values"]
