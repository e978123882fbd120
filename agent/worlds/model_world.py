"""A world played in the generative model itself: for environments that register a model and no world."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from agent.models.base import with_limit


class ModelWorld:
    """Episodes sampled from ``model_of(params)`` with a generator seeded at every reset.

    The same interface as the gymnasium worlds: ``reset(seed)``, ``step(action)``, ``set_params``
    (applied from the next step), ``model_state()``, ``t`` and ``params``; ``obs`` is the state vector.
    """

    def __init__(self, model_of: Callable[[Any], Any], params: Any) -> None:
        self.model_of = model_of
        self.limit: int | None = None
        self.set_params(params)
        self.rng = np.random.default_rng(0)
        self.state: Any = None
        self.obs: Any = None
        self.t = 0

    def set_params(self, params: Any) -> None:
        self.params = params
        self.model = with_limit(self.model_of(params), self.limit)

    def set_limit(self, max_steps: int) -> None:
        """End every episode after ``max_steps`` steps (the run's step limit)."""
        self.limit = int(max_steps)
        self.model = with_limit(self.model, self.limit)

    def reset(self, seed: int) -> Any:
        self.rng = np.random.default_rng(int(seed))
        self.state = self.model.initial(self.rng)
        self.t = 0
        self.obs = self.model.state_vector(self.state)
        return self.obs

    def step(self, action: Any) -> tuple[Any, float, bool, bool]:
        """One step: ``action`` an index, or an array of floats for a model with a box action (``act_dim``)."""
        act = action if getattr(self.model, "act_dim", None) else int(action)
        self.state, reward, terminated = self.model.step(self.state, act, self.rng)
        self.t += 1
        self.obs = self.model.state_vector(self.state)
        return self.obs, float(reward), bool(terminated), self.t >= self.model.max_steps and not terminated

    def model_state(self) -> Any:
        return self.state
