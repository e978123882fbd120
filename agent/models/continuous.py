"""A generative model with a continuous (box) action, given as numba functions over a params array.

:class:`BoxDynamics` names the functions of one environment (Pendulum, MountainCarContinuous, a user's):
``step(fp, s, action, out) -> reward`` writes the next state into ``out``; ``observe(s, out)`` writes what a policy
sees; ``terminal(fp, s)`` says whether ``s`` ends the episode; ``initial(rng)`` samples a start state. The
continuous search (:mod:`agent.search.continuous`) runs them in its compiled rollouts; :class:`BoxModel` binds
them to one params value with the :class:`~agent.models.base.Model` interface that worlds and the α sweep use,
its actions arrays of ``act_dim`` floats.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from agent.models.base import ParamError, check_max_steps


@dataclass(frozen=True)
class BoxDynamics:
    """The compiled functions of one environment with a box action, and their shapes: ``state_dim`` floats of
    state, ``obs_dim`` of observation, the action box ``low``/``high`` (the environment's own bounds; the step
    clips as the environment does), and ``max_steps`` (its time limit)."""

    name: str
    step: Any
    observe: Any
    terminal: Any
    initial: Callable[[np.random.Generator], np.ndarray]
    state_dim: int
    obs_dim: int
    low: tuple[float, ...]
    high: tuple[float, ...]
    max_steps: int


class VectorStates:
    """What a model whose states are float64 vectors of ``state_size`` numbers shares: ``key``, ``state_vector`` and
    ``make_state`` (a planning state from the wire's numbers, its ``wire_field``)."""

    name: str
    state_size: int
    wire_field = "observation"

    def key(self, state: np.ndarray) -> tuple[float, ...]:
        return tuple(float(v) for v in state)

    def state_vector(self, state: np.ndarray) -> np.ndarray:
        return np.asarray(state, dtype=np.float64)

    def make_state(self, values: Any) -> np.ndarray:
        """A planning state from ``state_size`` numbers; ValueError naming the wire's field otherwise."""
        s = np.asarray(values, dtype=np.float64).reshape(-1)
        if s.shape[0] != self.state_size:
            raise ValueError(f"{self.wire_field}: {self.name} needs {self.state_size} values, got {s.shape[0]}")
        return s


class BoxModel(VectorStates):
    """:class:`BoxDynamics` bound to ``params`` (packed into ``fp``): ``step(state, action, rng)``, ``initial``,
    ``key`` and ``state_vector`` over float64 state arrays; deterministic (``rng`` is not drawn from)."""

    def __init__(self, dynamics: BoxDynamics, params: Any, fp: np.ndarray, max_steps: int | None = None) -> None:
        self.dynamics, self.params = dynamics, params
        self.fp = np.asarray(fp, dtype=np.float64)
        self.name = dynamics.name
        self.max_steps = dynamics.max_steps if max_steps is None else check_max_steps(max_steps)
        self.low, self.high = np.asarray(dynamics.low, np.float64), np.asarray(dynamics.high, np.float64)
        self.act_dim, self.state_size = int(self.low.shape[0]), int(dynamics.state_dim)
        self.n_actions = 0  # no discrete actions: the searches over discrete actions refuse it

    def initial(self, rng: np.random.Generator | None) -> np.ndarray:
        """A start state (``rng`` None: the seed-0 generator's)."""
        return np.asarray(self.dynamics.initial(np.random.default_rng(0) if rng is None else rng), np.float64)

    def check_action(self, action: Any) -> np.ndarray:
        """``action`` as ``act_dim`` finite floats, else a ParamError naming ``action``."""
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape[0] != self.act_dim or not np.isfinite(a).all():
            raise ParamError("action", f"expected {self.act_dim} finite numbers, got {np.asarray(action).tolist()!r}")
        return a

    def step(self, state: np.ndarray, action: Any, rng: np.random.Generator | None = None
             ) -> tuple[np.ndarray, float, bool]:
        """``(next_state, reward, terminated)`` from ``state`` under ``action``; ``state`` is not modified."""
        out = np.empty(self.dynamics.state_dim)
        reward = self.dynamics.step(self.fp, np.asarray(state, np.float64), self.check_action(action), out)
        return out, float(reward), bool(self.dynamics.terminal(self.fp, out))

    def observe(self, state: np.ndarray) -> np.ndarray:
        """What a policy sees at ``state``."""
        out = np.empty(self.dynamics.obs_dim)
        self.dynamics.observe(np.asarray(state, np.float64), out)
        return out

    def step_batch(self, states: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``step`` of each row: ``(next (n, state_dim), rewards (n,), terminated (n,))``."""
        n = len(states)
        out, rewards, ended = np.empty((n, self.dynamics.state_dim)), np.empty(n), np.empty(n, np.bool_)
        _step_rows(self.dynamics.step, self.dynamics.terminal, self.fp, np.asarray(states, np.float64),
                   np.asarray(actions, np.float64), out, rewards, ended)
        return out, rewards, ended

    def observe_batch(self, states: np.ndarray) -> np.ndarray:
        """``observe`` of each row, shape ``(n, obs_dim)``."""
        out = np.empty((len(states), self.dynamics.obs_dim))
        _observe_rows(self.dynamics.observe, np.asarray(states, np.float64), out)
        return out


@njit(nogil=True)
def _step_rows(step, terminal, fp, states, actions, out, rewards, ended):  # pragma: no cover (compiled)
    for i in range(states.shape[0]):
        rewards[i] = step(fp, states[i], actions[i], out[i])
        ended[i] = terminal(fp, out[i])


@njit(nogil=True)
def _observe_rows(observe, states, out):  # pragma: no cover (compiled)
    for i in range(states.shape[0]):
        observe(states[i], out[i])


__all__ = ["BoxDynamics", "BoxModel", "VectorStates"]
