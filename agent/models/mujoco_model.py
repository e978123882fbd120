"""A MuJoCo task (:class:`agent.models.mujoco_task.MujocoTask`) with the model interface of a box action.

:class:`MujocoModel` is what a registered MuJoCo spec's ``model(params)`` returns: ``initial``, ``step(state, action,
rng)``, ``key``, ``state_vector`` and ``make_state`` over the task's state vectors, and the task's batch steps for
the search's rollouts in lockstep (:class:`agent.search.batched.BatchedSearch`). The task is read from gymnasium once
a process per env id; a new params value copies three arrays onto its own ``MjModel``.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from agent.errors import MissingDependency
from agent.models.base import check_max_steps
from agent.models.continuous import VectorStates


@functools.cache
def base_task(env_id: str) -> Any:
    """The task of ``env_id`` at its own params, read from gymnasium once a process (MissingDependency where
    ``mujoco`` is not installed)."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        raise MissingDependency("env", f"{env_id} is modelled over mujoco, which is not installed here: pip install "
                                       "'pamcts[mujoco]'")
    from agent.models.mujoco_task import MujocoTask

    return MujocoTask(env_id)


class MujocoModel(VectorStates):
    """``env_id``'s MuJoCo task at ``params`` (:class:`~agent.models.mujoco_task.MujocoParams`), named ``name``,
    episodes of ``max_steps`` (None: the task's). Deterministic: ``rng`` is drawn from only by ``initial``."""

    n_actions = 0  # no discrete actions: the searches over discrete actions refuse it
    wire_field = "snapshot"  # the observation leaves out the body's position: the whole state travels as the snapshot

    def __init__(self, name: str, env_id: str, params: Any, max_steps: int | None = None) -> None:
        self.name, self.params = name, params
        self.task = base_task(env_id).with_params(params)
        self.max_steps = self.task.max_steps if max_steps is None else check_max_steps(max_steps)
        self.low, self.high = self.task.low, self.task.high
        self.act_dim, self.obs_dim = int(self.task.act_dim), int(self.task.obs_dim)
        self.state_size = int(self.task.state_size)

    def initial(self, rng: np.random.Generator | None) -> np.ndarray:
        return self.task.initial(rng)

    def step(self, state: np.ndarray, action: Any, rng: np.random.Generator | None = None
             ) -> tuple[np.ndarray, float, bool]:
        return self.task.step(state, np.asarray(action))  # a float32 action costs as gymnasium costs it

    def observe(self, state: np.ndarray) -> np.ndarray:
        return self.task.observe(state)

    def step_batch(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.task.step_batch(states, actions)

    def observe_batch(self, states: np.ndarray) -> np.ndarray:
        return self.task.observe_batch(states)


__all__ = ["MujocoModel", "base_task"]
