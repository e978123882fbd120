"""A gymnasium env whose params are attributes of its unwrapped env, as a world: :class:`AttrWorld`.

Acrobot-v1 and MountainCar-v0 (and a user's env of that shape) are played here: the params are set as
attributes before the next step, and the planning state is read off the unwrapped env's ``state``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from agent.worlds.classic import _GymWorld


class AttrWorld(_GymWorld):
    """``gym.make(env_id)`` with ``params``' fields set on the unwrapped env (``attrs`` renames a field:
    Acrobot's ``link_mass_1`` is ``LINK_MASS_1``); ``state_type`` builds the model state from its ``state``."""

    def __init__(self, env_id: str, params: Any, state_type: Callable[..., Any] = tuple,
                 attrs: Mapping[str, str] | None = None, max_steps: int | None = None) -> None:
        env = gym.make(env_id) if max_steps is None else gym.make(env_id, max_episode_steps=max_steps)
        super().__init__(env, params)
        self.env_name = env_id
        self.attrs = dict(attrs or {})
        self.state_type = state_type
        self.set_params(params)

    def set_params(self, params: Any) -> None:
        u = self.env.unwrapped
        for f in dataclasses.fields(params):
            setattr(u, self.attrs.get(f.name, f.name), getattr(params, f.name))
        self.params = params

    def model_state(self) -> Any:
        values = [float(v) for v in np.asarray(self.env.unwrapped.state, dtype=np.float64)]
        return tuple(values) if self.state_type is tuple else self.state_type(*values)
