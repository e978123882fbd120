"""Any gymnasium env whose state can be copied, as a generative model: the slow, general path.

This is the paper's own approach: a planning state *is* a copy of the environment. To step a state,
:class:`GymCopyModel` copies it, steps the copy and returns the copy as the next state, so the
state the search holds is never modified. It needs nothing of the environment beyond gymnasium's
``reset`` / ``step``, a ``Discrete`` action space, and a way to copy the env:

* by default ``copy.deepcopy`` of the unwrapped env (its spaces and ``spec`` are shared, not copied:
  they are static);
* ``clone`` only: ``clone(env) -> env``, a faster copy of your own (the copy must be steppable);
* ``clone`` and ``restore``: ``clone(env) -> snapshot`` and ``restore(env, snapshot)``, the
  save/restore pair of emulators such as the ALE (``cloneState`` / ``restoreState``); the model
  then keeps one private env, restores a snapshot into it, steps it and snapshots it again.

Chance: with ``noise="search"`` (the default) the copy draws its randomness from the ``rng`` the
search passes to :meth:`GymCopyModel.step` (the env's ``np_random`` is that generator for the step),
so a stochastic env is a proper generative model. ``noise="copy"`` keeps the copied generator: the
copy replays the very draws the real env would make (a determinisation; used to check replays).

Params: a copy carries the physics of the env it was copied from, but the model plans with *its*
params (the estimate, after a change). So the first step from a state whose params are not the
model's applies them to the copy (``set_params(env, params)``; default: the env's own
``set_params`` method, else one attribute per params field). With ``clone`` + ``restore`` the
private env has the model's params and the snapshot must hold the dynamic state only.

It is slow next to the compiled search: every tree step is a Python copy (rollouts step one copy in
place, see :meth:`GymCopyModel.rollout_leaf`); docs/extending.md has the measured iterations/s.
:func:`agent.envs.gym_copy.gym_spec` builds a registrable :class:`~agent.envs.spec.EnvSpec` around
it whose world is the gymnasium env itself (:class:`GymWorld`). This module imports no other layer
(the layers: README, tests/unit/api/test_layers.py).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agent.models.base import ParamError, start_rng

NOISES = ("search", "copy")
#: The attribute :class:`GymWorld` marks its env's params with (immutable: copies share it).
PARAMS_ATTR = "_pamcts_params"


class GymState(NamedTuple):
    """A planning state: the env copy (or the ``clone`` snapshot), its observation and its params.

    ``params`` is the params value the copy's physics are set to (None for a snapshot, whose physics
    are the model's own).
    """

    env: Any
    obs: Any
    params: Any


@dataclasses.dataclass(frozen=True)
class NoParams:
    """The params of an env with nothing to change."""

    def to_dict(self) -> dict:
        return {}


def apply_params(env: Any, params: Any) -> None:
    """Default ``set_params``: the env's own ``set_params(params)``, else one attribute per params field."""
    if hasattr(env, "set_params"):
        env.set_params(params)
        return
    for f in dataclasses.fields(params) if dataclasses.is_dataclass(params) else ():
        if not hasattr(env, f.name):
            raise ParamError(f.name, f"{type(env).__name__} has no attribute {f.name!r}; give set_params=")
        setattr(env, f.name, getattr(params, f.name))


#: Values ``copy.deepcopy`` returns as they are.
_ATOMIC = frozenset({int, float, bool, str, bytes, complex, type(None)})


@functools.cache
def _plain(cls: type) -> bool:
    """Whether ``copy.deepcopy`` of a ``cls`` instance is: a new instance with a deep copy of ``__dict__``."""
    return (getattr(cls, "__deepcopy__", None) is None and cls.__reduce_ex__ is object.__reduce_ex__
            and cls.__reduce__ is object.__reduce__ and cls.__getstate__ is object.__getstate__
            and not hasattr(cls, "__setstate__") and not any(_slots(k) for k in cls.__mro__))


def _slots(cls: type) -> set[str]:
    """The slots ``cls`` itself declares, other than ``__dict__`` and ``__weakref__`` (``Generic``'s: none)."""
    slots = vars(cls).get("__slots__", ())
    return set((slots,) if isinstance(slots, str) else slots) - {"__dict__", "__weakref__"}


def copy_env(env: Any, share_rng: bool = False) -> Any:
    """``copy.deepcopy`` of ``env``, sharing its spaces, spec and params (and its generator with ``share_rng``).

    A plain env class (no copy hooks, no ``__slots__``) is copied the way ``deepcopy`` would, without
    its per-attribute bookkeeping (about 2.5x faster on CartPole); anything else by ``deepcopy`` itself.
    """
    static = [getattr(env, name, None) for name in ("action_space", "observation_space", "spec", PARAMS_ATTR)]
    if share_rng:
        static.append(getattr(env, "_np_random", None))
    memo = {id(v): v for v in static if v is not None}
    cls = type(env)
    if not _plain(cls):
        return copy.deepcopy(env, memo)
    new = cls.__new__(cls)
    memo[id(env)] = new
    state = {}
    for name, value in env.__dict__.items():
        if type(value) in _ATOMIC:
            state[name] = value
        elif id(value) in memo:
            state[name] = memo[id(value)]
        elif type(value) is np.ndarray and not value.dtype.hasobject:
            state[name] = memo[id(value)] = value.copy()  # what ndarray.__deepcopy__ does for such arrays
        else:
            state[name] = copy.deepcopy(value, memo)
    new.__dict__.update(state)
    return new


def observation_key(obs: Any) -> Any:
    """A hashable identity of an observation: its bytes (dict and tuple observations: per part)."""
    if isinstance(obs, Mapping):
        return tuple((k, observation_key(obs[k])) for k in sorted(obs))
    if isinstance(obs, tuple):
        return tuple(observation_key(o) for o in obs)
    a = np.asarray(obs)
    return (a.dtype.str, a.shape, a.tobytes())


class GymCopyModel:
    """A :class:`~agent.models.base.Model` over a gymnasium env, by copying its state.

    ``make_env(params)`` builds the env (wrapped or not) with ``params`` applied; the model steps the
    unwrapped env (``unwrap=False``: the whole wrapper stack is copied and stepped). ``max_steps``:
    the episode limit (default: the env's ``max_episode_steps``). ``key(state)``: the identity of a
    chance outcome (default: the observation's bytes, right for a deterministic env or a discrete
    one; continuous noise gives a new key every draw — cap the outcomes with ReferenceSearch's
    ``max_outcomes``).
    """

    def __init__(self, make_env: Callable[[Any], gym.Env], params: Any = None,
                 clone: Callable[[Any], Any] | None = None, restore: Callable[[Any, Any], None] | None = None,
                 *, set_params: Callable[[Any, Any], None] | None = None, key: Callable[[GymState], Any] | None = None,
                 noise: str = "search", unwrap: bool = True, max_steps: int | None = None,
                 name: str | None = None) -> None:
        if noise not in NOISES:
            raise ParamError("noise", f"{noise!r}; accepted: {', '.join(NOISES)}")
        if restore is not None and clone is None:
            raise ParamError("restore", "restore needs clone (clone(env) -> snapshot, restore(env, snapshot))")
        self.params = NoParams() if params is None else params
        outer = make_env(self.params)
        self._env = outer.unwrapped if unwrap else outer  # the template copies are made of
        space = self._env.action_space
        if not isinstance(space, spaces.Discrete):
            raise ParamError("env", f"GymCopyModel plans over a Discrete action space, not {space}")
        self.n_actions = int(space.n)
        self._first_action = int(space.start)
        self.observation_space = self._env.observation_space
        spec = getattr(outer, "spec", None)
        limit = max_steps if max_steps is not None else getattr(spec, "max_episode_steps", None)
        if limit is None or int(limit) < 1:
            raise ParamError("max_steps", "the env has no max_episode_steps; give max_steps=")
        self.max_steps = int(limit)
        self.name = name or getattr(spec, "id", None) or type(self._env).__name__
        self.noise = noise
        self._clone, self._restore = clone, restore
        self._set_params = set_params or apply_params
        self._key = key
        self._obs0, _ = self._env.reset(seed=0)

    # -- copies ------------------------------------------------------------------------------------

    def capture(self, env: Any, obs: Any) -> GymState:
        """The planning state of a live env (unwrapped: as the model steps it) and its observation."""
        if self._restore is not None:
            return GymState(self._clone(env), obs, None)
        return GymState(self._copy(env), obs, getattr(env, PARAMS_ATTR, None))

    def _copy(self, env: Any) -> Any:
        if self._clone is not None:
            return self._clone(env)
        return copy_env(env, share_rng=self.noise == "search")

    def _live(self, state: GymState, rng: np.random.Generator) -> Any:
        """A steppable env in ``state``, with the model's params and noise; ``state`` is not modified."""
        if self._restore is not None:
            env = self._env
            self._restore(env, state.env)
        else:
            env = self._copy(state.env)
            if state.params is not self.params and state.params != self.params and not isinstance(
                    self.params, NoParams):
                self._set_params(env, self.params)
        if self.noise == "search":
            env.np_random = rng  # this step's randomness is the search's
        return env

    # -- the Model protocol ------------------------------------------------------------------------

    def initial(self, rng: np.random.Generator | None) -> GymState:
        env = self._env if self._restore is not None else self._copy(self._env)
        obs, _ = env.reset(seed=int(start_rng(rng).integers(2**31)))
        return self._after(env, obs)

    def step(self, state: GymState, action: int, rng: np.random.Generator) -> tuple[GymState, float, bool]:
        env = self._live(state, rng)
        obs, reward, terminated, _, _ = env.step(self._first_action + int(action))
        return self._after(env, obs), float(reward), bool(terminated)

    def _after(self, env: Any, obs: Any) -> GymState:
        if self._restore is not None:
            return GymState(self._clone(env), obs, None)
        return GymState(env, obs, self.params)

    def key(self, state: GymState) -> Any:
        return self._key(state) if self._key is not None else observation_key(state.obs)

    def state_vector(self, state: GymState) -> np.ndarray:
        """The observation as float64 (a Discrete one as its index; Dict / Tuple ones flattened)."""
        if isinstance(self.observation_space, spaces.Box | spaces.Discrete):
            return np.asarray(state.obs, dtype=np.float64).ravel()
        return np.asarray(spaces.flatten(self.observation_space, state.obs), dtype=np.float64)

    @property
    def obs_dim(self) -> int:
        """Length of :meth:`state_vector` (the stale Q-network's input)."""
        return int(np.asarray(self.state_vector(GymState(None, self._obs0, None))).size)

    def from_observation(self, observation: Sequence[float], put: Callable[[Any, np.ndarray], None]) -> GymState:
        """A planning state from a wire observation: ``put(env, obs)`` writes it into a reset env
        (CartPole: ``env.state = obs``). Only right where the observation is the whole state."""
        space = self.observation_space
        values = np.asarray(observation, dtype=np.float64).reshape(space.shape)  # as sent: float64
        env = self._env if self._restore is not None else self._copy(self._env)
        put(env, values)
        return self._after(env, values.astype(space.dtype) if space.dtype is not None else values)

    # -- search helpers ----------------------------------------------------------------------------

    def rollout_leaf(self, model: Any, state: GymState, t: int, depth_left: int, gamma: float,
                     rng: np.random.Generator) -> float:
        """ReferenceSearch's rollout leaf, uniformly random, on one copy stepped in place."""
        env = None
        g, disc = 0.0, 1.0
        for _ in range(depth_left):
            if t >= self.max_steps:
                break
            env = env if env is not None else self._live(state, rng)
            _, r, term, _, _ = env.step(self._first_action + int(rng.integers(self.n_actions)))
            g += disc * float(r)
            disc *= gamma
            t += 1
            if term:
                break
        return g


class GymWorld:
    """A gymnasium env as a world (``reset(seed)``, ``step``, ``set_params``, ``model_state``, ``t``)."""

    def __init__(self, env: gym.Env, params: Any, model: GymCopyModel,
                 set_params: Callable[[Any, Any], None] | None = None, unwrap: bool = True) -> None:
        self.env = env
        self.model = model
        self._set = set_params or apply_params
        self._unwrap = unwrap
        self.params = params
        self.t = 0
        self.obs: Any = None
        self.set_params(params)

    def reset(self, seed: int) -> Any:
        self.obs, _ = self.env.reset(seed=int(seed))
        self.t = 0
        return self.obs

    def step(self, action: int) -> tuple[Any, float, bool, bool]:
        self.obs, r, term, trunc, _ = self.env.step(self.model._first_action + int(action))
        self.t += 1
        return self.obs, float(r), bool(term), bool(trunc)

    def set_params(self, params: Any) -> None:
        """Change the physics between steps."""
        target = self.env.unwrapped if self._unwrap else self.env
        if not isinstance(params, NoParams):
            self._set(target, params)
        setattr(target, PARAMS_ATTR, params)  # the params a copy of this env carries
        self.params = params

    def model_state(self) -> GymState:
        return self.model.capture(self.env.unwrapped if self._unwrap else self.env, self.obs)


__all__ = ["GymCopyModel", "GymState", "GymWorld", "NoParams", "apply_params", "copy_env", "observation_key"]
