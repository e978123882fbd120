"""A gymnasium env as a registrable environment, planned by copying it: :func:`gym_spec`.

The slow, general path (:mod:`agent.models.gym_copy`): the model is :class:`GymCopyModel`, the world
the gymnasium env itself (:class:`GymWorld`), the search the plain-Python reference UCT with its
rollouts on one copy. docs/extending.md has the measured iterations/s.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np

from agent.envs.spec import EnvSpec, Preset, StaleQSpec, number_params
from agent.models.base import ParamError
from agent.models.gym_copy import GymCopyModel, GymState, GymWorld, NoParams, apply_params
from agent.search.reference import ReferenceSearch
from agent.search.types import SearchConfig

#: The α sweep of a copied env: 3 α, 2 episodes of 50 steps a round at 5 iterations a decision, so a sweep
#: takes seconds at the copied path's ~1,000 iterations/s (the default 21 α x 8 episodes x 200 steps took hours).
GYM_COPY_PRESET = Preset(sweep_score="auto", sweep_grid=(0.0, 0.5, 1.0), sweep_iterations=5, sweep_episodes=2,
                         sweep_horizon=50)


def gym_spec(name: str, env: str | Callable[[Any], gym.Env], params: type | None = None, *,
             set_params: Callable[[Any, Any], None] | None = None, clone: Callable[[Any], Any] | None = None,
             restore: Callable[[Any, Any], None] | None = None, key: Callable[[GymState], Any] | None = None,
             noise: str = "search", unwrap: bool = True, max_steps: int | None = None,
             make_kwargs: Mapping[str, Any] | None = None, search_config: SearchConfig | None = None,
             max_outcomes: int | None = None, put_observation: Callable[[Any, np.ndarray], None] | None = None,
             module: str | None = None, **fields: Any) -> EnvSpec:
    """An :class:`~agent.envs.spec.EnvSpec` for a gymnasium env planned by :class:`GymCopyModel`.

    ``env``: a registered gymnasium id (made with ``make_kwargs``) or ``make_env(params) -> gym.Env``.
    ``params``: a frozen dataclass of numbers with ``to_dict()`` whose fields are the ``--set`` keys
    (default: none). The world is the env itself; the search is the reference UCT with rollouts on
    one copy (``max_outcomes``: its cap on chance children). ``put_observation(env, obs)`` lets the
    daemon plan from the wire observation (only where the observation is the whole state).
    ``module``: the importable module that registers the spec (default: the caller's), for spawned
    processes. Other ``fields`` go to the EnvSpec (``summary``, ``noise_keys``, ``stale_q`` …).
    """
    cls = params or NoParams
    if not (dataclasses.is_dataclass(cls) and hasattr(cls, "to_dict")):
        raise ParamError("params", f"{getattr(cls, '__name__', cls)!r}: expected a dataclass with to_dict()")
    setter = set_params or apply_params
    kwargs = dict(make_kwargs or {})
    if max_steps is not None and isinstance(env, str):
        kwargs.setdefault("max_episode_steps", max_steps)  # the world truncates where the model stops

    def make_env(values: Any) -> gym.Env:
        made = gym.make(env, **kwargs) if isinstance(env, str) else env(values)
        if not isinstance(values, NoParams):
            setter(made.unwrapped if unwrap else made, values)
        return made

    options = dict(clone=clone, restore=restore, set_params=setter, key=key, noise=noise, unwrap=unwrap,
                   max_steps=max_steps, name=name)

    def model(values: Any) -> GymCopyModel:
        return GymCopyModel(make_env, values, **options)

    def world(values: Any) -> GymWorld:
        return GymWorld(make_env(values), values, model(values), setter, unwrap)

    def search(m: GymCopyModel, config: SearchConfig) -> ReferenceSearch:
        leaf = m.rollout_leaf if config.leaf == "rollout" else None
        return ReferenceSearch(m, config, leaf=leaf, max_outcomes=max_outcomes)

    # register() remembers the module of the model factory for spawned processes: the caller's
    model.__module__ = module or sys._getframe(1).f_globals.get("__name__", __name__)
    if put_observation is not None:
        fields.setdefault("decode_observation", lambda m, obs, step: m.from_observation(obs, put_observation))
    fields.setdefault("best", GYM_COPY_PRESET)
    fields.setdefault("stale_q", StaleQSpec(encoding=f"gym-observation:{name}",
                                            obs_dim=lambda values: model(values).obs_dim))
    return EnvSpec(name=name, set_keys=tuple(f.name for f in dataclasses.fields(cls)),
                   params=lambda sets: number_params(cls, sets), model=model, world=world,
                   search_config=search_config or SearchConfig(), search=search, **fields)


__all__ = ["GYM_COPY_PRESET", "gym_spec"]
