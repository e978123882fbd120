"""A model given as numba functions over a params array: the compiled UCT searches it at compiled speed.

A user (and the built-in Acrobot and MountainCar) describes an environment by a :class:`Dynamics`:

* ``step(fp, s, a, out) -> (reward, terminated)``: an ``@njit`` function; ``fp`` is the float64 params
  array, ``s`` the float64 state vector, ``a`` the action (an int), ``out`` the array to write the next
  state into. It must not keep or modify ``s``. Randomness, where the model has any, comes from numba's
  ``np.random`` (seeded by the search) and ``deterministic=False`` says so.
* ``initial(fp, rng) -> state vector``: plain Python, run once per episode, drawing from ``rng``.
* ``features(s, out)`` (optional, ``@njit``): the stale Q network's input (``n_features`` floats) of a
  state; default the state vector itself.

:class:`CompiledModel` binds a :class:`Dynamics` to one params value: it is a
:class:`~agent.models.base.Model` (``initial`` / ``step`` / ``key`` / ``state_vector``) and
:class:`agent.search.uct.UCTSearch` runs its ``step`` inside the compiled tree search. docs/extending.md
shows a whole example (``examples/compiled_model.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from agent.models.base import ParamError, start_rng


@njit(cache=True)
def identity_features(s: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The default stale-Q input: the state vector as it is."""
    for i in range(s.shape[0]):
        out[i] = s[i]


@njit(cache=True)
def _seed(value: int) -> None:  # pragma: no cover (compiled)
    np.random.seed(value)


@dataclass(frozen=True)
class Dynamics:
    """An environment as compiled functions (see the module docstring for each signature)."""

    name: str
    step: Any
    initial: Callable[[np.ndarray, np.random.Generator], Sequence[float]]
    dim: int
    n_actions: int
    max_steps: int
    features: Any = identity_features
    n_features: int | None = None
    deterministic: bool = True
    state_type: Callable[..., Any] = tuple

    def __post_init__(self) -> None:
        for name in ("dim", "n_actions", "max_steps"):
            if int(getattr(self, name)) < 1:
                raise ParamError(name, f"{getattr(self, name)!r} is outside the accepted range [1, inf)")
        for name in ("step", "features"):
            if not hasattr(getattr(self, name), "py_func"):
                raise ParamError(name, f"{name} must be an @numba.njit function, got {getattr(self, name)!r}")
        if self.n_features is None:
            object.__setattr__(self, "n_features", int(self.dim))


class CompiledModel:
    """A :class:`Dynamics` bound to one params value ``params``, packed as ``fp`` (float64 array)."""

    def __init__(self, dynamics: Dynamics, params: Any, fp: np.ndarray, max_steps: int | None = None) -> None:
        self.dynamics = dynamics
        self.params = params
        self.fp = np.ascontiguousarray(fp, dtype=np.float64)
        self.name = dynamics.name
        self.n_actions = int(dynamics.n_actions)
        self.max_steps = int(max_steps if max_steps is not None else dynamics.max_steps)

    def initial(self, rng: np.random.Generator | None) -> Any:
        """A start state drawn by the dynamics' ``initial`` (``None``: the seed-0 start)."""
        return self.make_state(self.dynamics.initial(self.fp, start_rng(rng)))

    def step(self, state: Any, action: int, rng: np.random.Generator | None = None) -> tuple[Any, float, bool]:
        """One transition through the compiled ``step`` (a stochastic model draws its seed from ``rng``)."""
        if not self.dynamics.deterministic:
            _seed(int(start_rng(rng).integers(2**32)))
        out = np.empty(self.dynamics.dim)
        r, term = self.dynamics.step(self.fp, self.state_vector(state), int(action), out)
        return self.make_state(out), float(r), bool(term)

    def make_state(self, vector: Any) -> Any:
        """The model state of a state vector (a ``state_type``, default a tuple of floats)."""
        values = [float(v) for v in np.asarray(vector, dtype=np.float64)]
        kind = self.dynamics.state_type
        return tuple(values) if kind is tuple else kind(*values)

    def key(self, state: Any) -> Any:
        return tuple(state)

    def state_vector(self, state: Any) -> np.ndarray:
        return np.asarray(state, dtype=np.float64)

    def features(self, state: Any) -> np.ndarray:
        """The stale Q network's input of ``state`` (the dynamics' ``features``)."""
        out = np.zeros(self.dynamics.n_features)
        self.dynamics.features(self.state_vector(state), out)
        return out


__all__ = ["CompiledModel", "Dynamics", "identity_features"]
