"""A model given as numba functions as a registrable environment: :func:`compiled_spec`.

The fast path for a continuous-state model of your own (:mod:`agent.models.compiled`): write ``step``
(and optionally ``features``) as ``@njit`` functions over a params array, and the compiled UCT searches
it (:class:`agent.search.compiled.CompiledUCT`), its leaves valued by the stale Q network. The built-in
Acrobot and MountainCar are made with it (:mod:`agent.envs.control`); docs/extending.md shows a user's.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from agent.envs.spec import DriftPreset, EnvSpec, EstimationSpec, Preset, StaleQSpec, WireCodec, number_params
from agent.models.base import ParamError
from agent.search.types import SearchConfig

if TYPE_CHECKING:
    from agent.models.compiled import CompiledModel, Dynamics

#: The search of a compiled model: UCB1 on the tree's values scaled to [0, 1] (so c does not depend on the
#: reward scale), leaves valued by the stale Q after a 10-step uniform rollout, at the stale Q's discount, and each
#: decision a fortified rollout over the stale policy (never below it on an exact model; docs/defaults.md,
#: "Compiled models").
COMPILED_SEARCH = SearchConfig(c=1.0, selection="ucb1-normalized", max_depth=200, leaf="bootstrap", rollout_depth=10,
                               guard="fortified")

#: The α sweep of a compiled model: five α, each scored by 3 simulated episodes of at most 200 steps searched
#: at 50 iterations a decision (a sweep of some seconds); where the params drift every step (NS-Gym) α = 0.5:
#: at NS-Gym's 20 iterations the search alone did not reach Acrobot's goal (docs/defaults.md).
COMPILED_PRESET = Preset(sweep_score="episodes", sweep_grid=(0.0, 0.25, 0.5, 0.75, 1.0), sweep_iterations=50,
                         sweep_episodes=3, sweep_horizon=200, drift=DriftPreset(alpha=0.75))


def compiled_spec(name: str, dynamics: Dynamics | Callable[[], Dynamics], params: type, *,
                  pack: Callable[[Any], np.ndarray] | None = None, gym_id: str | None = None,
                  attrs: Mapping[str, str] | None = None,
                  search_config: SearchConfig | None = None, dqn: Mapping[str, Any] | None = None,
                  checkpoint: str | None = None, drift_keys: tuple[str, ...] = (), module: str | None = None,
                  **fields: Any) -> EnvSpec:
    """An :class:`~agent.envs.spec.EnvSpec` for ``dynamics`` with the params dataclass ``params``.

    ``dynamics``: a :class:`~agent.models.compiled.Dynamics`, or a function returning one, called when the
    model is first built (so that registering, listing and validating import no numba: the built-ins do so).

    ``pack(params) -> float64 array`` is the ``fp`` the compiled functions read (default
    ``params.as_array()``). ``gym_id``: a gymnasium env whose unwrapped attributes are the params (renamed
    by ``attrs``) and whose ``state`` is the model state: the world (:class:`agent.worlds.control.AttrWorld`);
    without one the world is the model itself. ``dqn`` / ``checkpoint``: the stale Q's training settings
    and shipped checkpoint stem. ``drift_keys``: the params the drift estimator tracks from observed
    transitions (:class:`agent.estimation.drift.compiled.CompiledDrift`, through the compiled ``step``;
    clipped into the ``estimation``'s ``noise_keys`` ranges): NS-Gym without notification, the detector's
    drift mode. Other ``fields`` go to the EnvSpec.
    """
    if not (dataclasses.is_dataclass(params) and hasattr(params, "to_dict")):
        raise ParamError("params", f"{getattr(params, '__name__', params)!r}: expected a dataclass with to_dict()")
    packer = pack or (lambda p: p.as_array())
    dyn = functools.cache(dynamics if not hasattr(dynamics, "step") else lambda: dynamics)

    def model(values: Any, max_steps: int | None = None) -> CompiledModel:
        from agent.models.compiled import CompiledModel

        return CompiledModel(dyn(), values, packer(values), max_steps)

    def world(values: Any) -> Any:
        if gym_id is None:
            from agent.worlds.model_world import ModelWorld

            return ModelWorld(model, values)
        from agent.worlds.control import AttrWorld

        return AttrWorld(gym_id, values, dyn().state_type, attrs, max_steps=dyn().max_steps)

    def decode(m: Any, observation: Any, step: int) -> Any:
        if len(observation) != dyn().dim:
            raise ValueError(f"observation: {name} needs {dyn().dim} values, got {len(observation)}")
        return m.make_state(observation)

    model.__module__ = module or sys._getframe(1).f_globals.get("__name__", __name__)
    fields.setdefault("stale_q", StaleQSpec(encoding=f"features:{name}", encoder=lambda values: model(values).features,
                                            obs_dim=lambda values: int(dyn().n_features), dqn=dict(dqn or {}),
                                            checkpoint=checkpoint))
    fields.setdefault("wire", WireCodec(decode_observation=decode))
    fields.setdefault("best", COMPILED_PRESET)
    if drift_keys:
        from agent.estimation.drift.compiled import compiled_drift

        estimation = fields.get("estimation") or EstimationSpec()
        ranges = {k: v for k, v in estimation.noise_keys.items() if k in drift_keys}
        fields["estimation"] = dataclasses.replace(estimation, drift_estimator=compiled_drift(model, tuple(drift_keys),
                                                                                            ranges))
    return EnvSpec(name=name, set_keys=tuple(f.name for f in dataclasses.fields(params)),
                   params=lambda sets: number_params(params, sets), model=model, world=world,
                   search_config=search_config or COMPILED_SEARCH, **fields)


__all__ = ["COMPILED_PRESET", "COMPILED_SEARCH", "compiled_spec"]
