"""The continuous search on a model stepped in batches (a MuJoCo task): the candidates' rollouts in lockstep.

:class:`BatchedSearch` values a batch of candidate actions as :func:`agent.search.continuous.candidate_values`
does on a compiled model: each candidate's reward, then ``depth − 1`` steps of the stale policy's mean action, then
the discounted critic where the rollout has not ended. Here the rows step together through the model's
``step_batch`` and the policy's networks run on all of them at once in numpy, so a step of ``n`` rollouts costs one
batched policy pass and ``n`` physics steps.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from agent.search.types import ContinuousConfig, rollout_depth


class BatchedSearch:
    """Candidate actions valued by rollouts in lockstep on a model with ``step_batch`` / ``observe_batch``
    (:class:`agent.models.mujoco_model.MujocoModel`); the same interface as
    :class:`~agent.search.continuous.ContinuousSearch`."""

    takes_value = True  # its rollouts follow the stale policy and end on its critic, at every α
    box = True  # over a box action: PA-MCTS is agent.pamcts.ContinuousPAMCTS

    def __init__(self, model: Any, config: ContinuousConfig | None = None) -> None:
        self.model, self.config = model, config or ContinuousConfig()

    @property
    def obs_dim(self) -> int:
        return int(self.model.obs_dim)

    def observe(self, state: np.ndarray) -> np.ndarray:
        return self.model.observe(state)

    def rebind(self, model: Any, exact: bool = True) -> None:
        """Search ``model`` (the same environment at other params) from the next decision on."""
        self.model = model

    def bind_value(self, policy: Any) -> None:
        """Nothing to bind: each :class:`~agent.pamcts.ContinuousPAMCTS` passes its policy to :meth:`values`."""

    def warm_up(self) -> None:
        """Nothing to compile."""

    def new_episode(self) -> None:
        """Nothing is kept between decisions."""

    def values(self, state: np.ndarray, cands: np.ndarray, policy: Any, steps_left: int = 1 << 30
               ) -> tuple[np.ndarray, np.ndarray, int]:
        """``(Ḡ, Q_stale, model steps)`` of each row of ``cands`` at ``state``, ``steps_left`` before the episode's
        step limit."""
        return batched_values(self.model, self.config, state, cands, policy, steps_left)


@functools.cache
def _blas() -> Any:
    """The process's BLAS thread pools (read once: a controller's ``limit`` then costs microseconds)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def batched_values(m: Any, config: ContinuousConfig, state: np.ndarray, cands: np.ndarray, policy: Any,
                   steps_left: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``(Ḡ, Q_stale, model steps)`` of the candidates ``cands`` at ``state`` on the model ``m`` (``step_batch``,
    ``observe_batch``), their rollouts in lockstep. ``Q_stale`` is the policy's critic (``q_values``: SAC) or, for a
    policy with a value alone (``values``: PPO), ``r(s, a) + γ·V_stale(s')`` through the candidate's own step; the
    rollouts end on the same (``Q_stale(s_d, π(s_d))``, or ``V_stale(s_d)``). BLAS runs on one thread meanwhile:
    the networks' small products gain nothing from more, and two processes' BLAS threads on two cores made a decision
    twice as slow (measured: 200 ms against 91 ms)."""
    with _blas().limit(limits=1, user_api="blas"):
        return _rollouts(m, config, state, cands, policy, steps_left)


def _rollouts(m: Any, config: ContinuousConfig, state: np.ndarray, cands: np.ndarray, policy: Any,
              steps_left: int) -> tuple[np.ndarray, np.ndarray, int]:
    n, depth = len(cands), rollout_depth(config, steps_left)
    gamma = policy.gamma if config.gamma is None else config.gamma
    critic = hasattr(policy, "q_values")
    s, g, ended = m.step_batch(np.repeat(np.asarray(state, np.float64)[None, :], n, axis=0), cands)
    if critic:
        q = policy.q_values(np.repeat(m.observe(state)[None, :], n, axis=0), cands)
    else:
        q = g + policy.gamma * np.where(ended, 0.0, policy.values(m.observe_batch(s)))
    g, alive, steps, disc = g.copy(), ~ended, n, gamma
    for _ in range(depth - 1):
        rows = np.flatnonzero(alive)
        if rows.size == 0:
            break
        nxt, r, ended = m.step_batch(s[rows], policy.mean_action(m.observe_batch(s[rows])))
        g[rows] += disc * r
        s[rows], alive[rows] = nxt, ~ended
        steps += rows.size
        disc *= gamma
    rows = np.flatnonzero(alive) if depth == config.depth else np.zeros(0, np.int64)
    if rows.size:
        obs = m.observe_batch(s[rows])
        g[rows] += disc * (policy.q_values(obs, policy.mean_action(obs)) if critic else policy.values(obs))
    return g, q, steps


__all__ = ["BatchedSearch", "batched_values"]
