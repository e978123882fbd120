"""PA-MCTS for a continuous action: candidate actions at the root from the stale policy, each valued by a rollout.

At the root the candidates are the stale policy's mean action, then, alternately, a draw from its distribution
and a uniform draw from the action box (:class:`agent.pamcts.Candidates`): the set widens by one with every iteration,
so a larger budget searches more actions. On a deterministic model one rollout values a candidate exactly:
``Ḡ(s, a)`` is the reward of ``a``, then ``depth − 1`` steps following the stale policy's mean action, then
``γ^depth · Q_stale(s_d, π(s_d))`` (:func:`candidate_values`). ``Q_stale(s, a)`` is the stale critic. Both are
the infinite-horizon discounted return the critic was trained on (SB3 bootstraps through a time limit), at its
γ, so α weighs two estimates of one quantity. The decision is ``argmax α·Q_stale + (1 − α)·Ḡ`` over the
candidates: :class:`agent.pamcts.ContinuousPAMCTS`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from agent.search.mlp import mlp_into
from agent.search.types import ContinuousConfig, rollout_depth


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
def candidate_values(step, observe, terminal, fp, s, cands, depth, boot, gamma, a_flat, a_sizes, q_flat, q_sizes,
                     low, high, g_out, q_out):  # pragma: no cover (compiled)
    """For each row ``a`` of ``cands``: ``q_out`` the stale critic's ``Q(s, a)``, ``g_out`` the return of ``a`` then
    ``depth − 1`` steps of the stale policy's mean action on the model, bootstrapped by the critic at its end where
    ``boot`` and no step ended the episode (``terminal``). Returns the model steps taken."""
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
        steps += 1
        disc = gamma
        ended = terminal(fp, cur)
        for _ in range(depth - 1):
            if ended:
                break
            observe(cur, obs)
            _act(obs, a_flat, a_sizes, low, high, sa, sb, u)
            g += disc * step(fp, cur, u, nxt)
            steps += 1
            disc *= gamma
            cur, nxt = nxt, cur
            ended = terminal(fp, cur)
        if boot and not ended:
            observe(cur, obs)
            _act(obs, a_flat, a_sizes, low, high, sa, sb, u)
            g += disc * _critic(obs, u, q_flat, q_sizes, low, high, qin, sa, sb)
        g_out[k] = g
        observe(s, obs)
    return steps


class ContinuousSearch:
    """The search over a box action on one :class:`~agent.models.continuous.BoxModel`: candidate actions valued by
    :func:`candidate_values` (``config``: the rollouts' depth, the candidates between looks at the clock). What a
    spec's ``search`` builds; :class:`~agent.pamcts.ContinuousPAMCTS` mixes its values with the stale critic."""

    takes_value = True  # its rollouts follow the stale policy and end on its critic, at every α
    box = True  # over a box action: PA-MCTS is agent.pamcts.ContinuousPAMCTS

    def __init__(self, model: Any, config: ContinuousConfig | None = None) -> None:
        self.model, self.config = model, config or ContinuousConfig()

    def rebind(self, model: Any, exact: bool = True) -> None:
        """Search ``model`` (the same environment at other params) from the next decision on (``exact``: it always
        is; nothing is kept from the params before)."""
        self.model = model

    def bind_value(self, policy: Any) -> None:
        """Nothing to bind: each :class:`~agent.pamcts.ContinuousPAMCTS` passes its policy to :meth:`values`."""

    def warm_up(self) -> None:
        """Nothing to compile before a policy is bound: :class:`~agent.pamcts.ContinuousPAMCTS` compiles the
        rollouts."""

    def new_episode(self) -> None:
        """Nothing is kept between decisions."""

    @property
    def obs_dim(self) -> int:
        return int(self.model.dynamics.obs_dim)

    def observe(self, state: np.ndarray) -> np.ndarray:
        """What the stale policy sees at ``state``."""
        out = np.empty(self.obs_dim)
        self.model.dynamics.observe(state, out)
        return out

    def values(self, state: np.ndarray, cands: np.ndarray, policy: Any, steps_left: int = 1 << 30
               ) -> tuple[np.ndarray, np.ndarray, int]:
        """``(Ḡ, Q_stale, model steps)`` of each row of ``cands`` at ``state``, ``steps_left`` before the episode's
        step limit."""
        if not hasattr(policy, "actor") or not hasattr(policy, "critic"):  # not a SAC: the rollouts in numpy
            from agent.search.batched import batched_values

            return batched_values(self.model, self.config, state, cands, policy, steps_left)
        g, q = np.empty(len(cands)), np.empty(len(cands))
        d, depth = self.model.dynamics, rollout_depth(self.config, steps_left)
        gamma = policy.gamma if self.config.gamma is None else self.config.gamma
        steps = candidate_values(d.step, d.observe, d.terminal, self.model.fp, state, cands, depth,
                                 depth == self.config.depth, gamma, *policy.actor, *policy.critic, policy.low,
                                 policy.high, g, q)
        return g, q, int(steps)


__all__ = ["ContinuousConfig", "ContinuousSearch", "candidate_values"]
