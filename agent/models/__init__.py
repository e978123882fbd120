"""Registry of the generative models by environment name, and ``--set KEY=VALUE`` parsing."""

from __future__ import annotations

from typing import Any

from agent.models.base import GAMMA, Model, ParamError, parse_number
from agent.models.cartpole import CartPoleModel, CartPoleParams
from agent.models.cliffwalking import CliffParams
from agent.models.cliffwalking import make_model as _cliff_model
from agent.models.frozenlake import FrozenLakeParams
from agent.models.frozenlake import make_model as _lake_model

ENVS = ("cartpole", "frozenlake", "cliffwalking", "lunarlander")

#: The ``--set`` keys each environment accepts.
SET_KEYS: dict[str, tuple[str, ...]] = {
    "cartpole": ("gravity", "masspole", "masscart", "length", "force_mag", "tau"),
    "frozenlake": ("p", "slip", "map"),
    "cliffwalking": ("p",),
    "lunarlander": ("wind_power", "turbulence_power", "gravity"),
}

__all__ = ["ENVS", "GAMMA", "Model", "ParamError", "SET_KEYS", "default_params", "make_model", "make_params"]


def _check_env(env: str) -> None:
    if env not in ENVS:
        raise ParamError("env", f"unknown environment {env!r}; accepted: {', '.join(ENVS)}")


def default_params(env: str) -> Any:
    """The stationary (training) parameters of ``env``."""
    return make_params(env, {})


def make_params(env: str, sets: dict[str, str] | None = None) -> Any:
    """Build a validated params value from ``--set`` strings; unknown keys raise naming the key."""
    _check_env(env)
    sets = dict(sets or {})
    for key in sets:
        if key not in SET_KEYS[env]:
            raise ParamError(key, f"unknown key for {env}; accepted: {', '.join(SET_KEYS[env])}")

    def num(key: str) -> float:
        try:
            return parse_number(sets[key])
        except (ValueError, ZeroDivisionError):
            raise ParamError(key, f"expected a number, got {sets[key]!r}") from None

    if env == "cartpole":
        return CartPoleParams(**{k: num(k) for k in sets})
    if env == "frozenlake":
        desc = tuple(sets["map"].split("/")) if "map" in sets else FrozenLakeParams().desc
        if "p" in sets and "slip" in sets:
            raise ParamError("slip", "give either p or slip, not both")
        if "slip" in sets:
            try:
                slip = tuple(parse_number(x) for x in sets["slip"].split(","))
            except (ValueError, ZeroDivisionError):
                raise ParamError("slip", f"expected P,Q1,Q2 numbers, got {sets['slip']!r}") from None
            return FrozenLakeParams(desc=desc, slip=slip)
        if "p" in sets:
            return FrozenLakeParams.from_p(num("p"), desc=desc)
        return FrozenLakeParams(desc=desc)
    if env == "cliffwalking":
        return CliffParams(**{k: num(k) for k in sets})
    from agent.models.lunarlander import LunarLanderParams

    return LunarLanderParams(**{k: num(k) for k in sets})


def make_model(env: str, params: Any) -> Any:
    """The plain (reference) model of ``env`` bound to ``params``."""
    _check_env(env)
    if env == "cartpole":
        return CartPoleModel(params)
    if env == "frozenlake":
        return _lake_model(params)
    if env == "cliffwalking":
        return _cliff_model(params)
    from agent.models.lunarlander import LunarLanderModel

    return LunarLanderModel(params)
