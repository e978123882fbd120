"""The environment registry: one :class:`EnvSpec` per environment, looked up by name."""

from agent.envs.check import check_spec
from agent.envs.registry import (
    GROUP,
    default_config,
    default_params,
    get,
    make_drift_estimator,
    make_estimator,
    make_model,
    make_params,
    make_search,
    make_world,
    names,
    noisy_estimate,
    register,
    specs,
    unregister,
)
from agent.envs.spec import PAPER, PRESETS, EnvSpec, Preset, StaleQSpec, cell_state, model_vector, number_params

__all__ = [
    "GROUP",
    "PAPER",
    "PRESETS",
    "EnvSpec",
    "Preset",
    "StaleQSpec",
    "cell_state",
    "check_spec",
    "default_config",
    "default_params",
    "get",
    "make_drift_estimator",
    "make_estimator",
    "make_model",
    "make_params",
    "make_search",
    "make_world",
    "model_vector",
    "names",
    "noisy_estimate",
    "number_params",
    "register",
    "specs",
    "unregister",
]
