"""The world the simulator node runs: real gymnasium envs whose parameters change between steps.

Every world has the same small interface: ``reset(seed) -> obs``, ``set_params(params)`` (applied
before the next step), ``step(action) -> (obs, reward, terminated, truncated)``, ``model_state()``
(the state the agent's model plans from), ``t`` (steps done this episode) and ``params``.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import numpy as np

from agent.models.cartpole import MAX_STEPS as CARTPOLE_STEPS
from agent.models.cartpole import CartPoleParams, CartPoleState
from agent.models.cliffwalking import CliffParams
from agent.models.frozenlake import MAX_STEPS as LAKE_STEPS
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import TabularState
from agent.worlds import cliff_env as _envs


class _GymWorld:
    env_name = ""

    def __init__(self, env: gym.Env, params: Any) -> None:
        self.env = env
        self.params = params
        self.t = 0
        self.obs: Any = None
        self.limit: int | None = None  # the run's step limit where it is not the env's own

    def set_limit(self, max_steps: int) -> None:
        """End every episode after ``max_steps`` steps (the env's ``TimeLimit`` is set to it, from the next reset)."""
        self.limit = int(max_steps)

    def reset(self, seed: int) -> Any:
        if self.limit is not None:
            _set_time_limit(self.env, self.limit)
        self.obs, _ = self.env.reset(seed=int(seed))
        self.t = 0
        return self.obs

    def step(self, action: Any) -> tuple[Any, float, bool, bool]:
        """One step of the env: ``action`` an index, or an array of floats where its action space is a box."""
        space = self.env.action_space
        act = np.asarray(action, dtype=space.dtype) if isinstance(space, gym.spaces.Box) else int(action)
        self.obs, r, term, trunc, _ = self.env.step(act)
        self.t += 1
        return self.obs, float(r), bool(term), bool(trunc)


def _set_time_limit(env: gym.Env, max_steps: int) -> None:
    """Set the ``TimeLimit`` wrappers of ``env`` to ``max_steps`` (one is added where there is none)."""
    wrapper: Any = env
    found = False
    while isinstance(wrapper, gym.Wrapper):
        if isinstance(wrapper, gym.wrappers.TimeLimit):
            wrapper._max_episode_steps = max_steps
            found = True
        wrapper = wrapper.env
    if not found:
        raise ValueError("max_steps: the world's env has no TimeLimit to set")


class CartPoleWorld(_GymWorld):
    """gymnasium ``CartPole-v1`` with the paper's 2500-step limit."""

    env_name = "cartpole"

    def __init__(self, params: CartPoleParams | None = None) -> None:
        super().__init__(gym.make("CartPole-v1", max_episode_steps=CARTPOLE_STEPS), params or CartPoleParams())
        self.set_params(self.params)

    def set_params(self, params: CartPoleParams) -> None:
        u = self.env.unwrapped
        u.gravity, u.masscart, u.masspole = params.gravity, params.masscart, params.masspole
        u.length, u.force_mag, u.tau = params.length, params.force_mag, params.tau
        u.total_mass = params.total_mass  # the derived values the paper's code forgot to update
        u.polemass_length = params.polemass_length
        self.params = params

    def model_state(self) -> CartPoleState:
        return CartPoleState(*(float(v) for v in self.env.unwrapped.state))


def _lake_probs(slip: tuple[float, float, float]) -> dict[int, float]:
    """Map gymnasium's P[s][a] order [(a-1)%4, a, (a+1)%4] to our slip vector [p, q1, q2]."""
    return {0: slip[2], 1: slip[0], 2: slip[1]}


class FrozenLakeWorld(_GymWorld):
    """gymnasium ``FrozenLake-v1`` (``success_rate``; the table rewritten for q1 != q2), 200 steps."""

    env_name = "frozenlake"

    def __init__(self, params: FrozenLakeParams | None = None) -> None:
        params = params or FrozenLakeParams()
        super().__init__(self._make(params), params)
        self.set_params(params)

    @staticmethod
    def _make(params: FrozenLakeParams) -> gym.Env:
        return gym.make("FrozenLake-v1", desc=list(params.desc), is_slippery=True,
                        success_rate=params.slip[0], max_episode_steps=LAKE_STEPS)

    def set_params(self, params: FrozenLakeParams) -> None:
        if params.desc != self.params.desc:  # a new map is a new env (takes effect at reset)
            self.env = self._make(params)
        order = _lake_probs(params.slip)
        for by_action in self.env.unwrapped.P.values():
            for a, trans in by_action.items():
                if len(trans) == 3:  # slippery (non-terminal) cell
                    by_action[a] = [(order[i], *tr[1:]) for i, tr in enumerate(trans)]
        self.params = params

    def model_state(self) -> TabularState:
        return TabularState(int(self.env.unwrapped.s), self.t)


class CliffWorld(_GymWorld):
    """Our registered ``pamcts/StochasticCliffWalking-v0`` at the params' size (the paper's 4x12: 100 moves).

    A change of ``p`` applies from the next step. A change of size is a new env that replaces this
    one at the next ``reset``: the episode under way ends on the grid it started on.
    """

    env_name = "cliffwalking"

    def __init__(self, params: CliffParams | None = None) -> None:
        params = params or CliffParams()
        super().__init__(self._make(params), params)
        self._next_env: gym.Env | None = None

    @staticmethod
    def _make(params: CliffParams) -> gym.Env:
        return gym.make(_envs.ENV_ID, p=params.p, rows=params.rows, cols=params.cols,
                        max_episode_steps=params.max_steps)

    def _size(self) -> tuple[int, int]:
        u = self.env.unwrapped.params
        return u.rows, u.cols

    def set_params(self, params: CliffParams) -> None:
        if (params.rows, params.cols) == self._size():
            self._next_env = None
            self.env.unwrapped.set_params(params)
        else:
            self._next_env = self._make(params)
            self.env.unwrapped.set_params(replace(params, rows=self._size()[0], cols=self._size()[1]))
        self.params = params

    def reset(self, seed: int) -> Any:
        if self._next_env is not None:
            self.env, self._next_env = self._next_env, None
        return super().reset(seed)

    def model_state(self) -> TabularState:
        return TabularState(int(self.env.unwrapped.s), self.t)


__all__ = ["CartPoleWorld", "CliffWorld", "FrozenLakeWorld"]
