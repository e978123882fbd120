"""What an environment is to NS-Gym: an :class:`NSGymSpec`, one field of its :class:`~agent.envs.spec.EnvSpec`.

NS-Gym (the ``ns-gym`` package) wraps a gymnasium env and moves its parameters every step; a
model-based agent gets the observation and ``env.get_planning_env()``, a copy that carries the current
parameters (full notification) or the initial ones. The functions here read such an env into a spec's
params (``params_from_dict`` form) and planning state, and move params along an estimated trend. They
only read attributes: nothing here imports ``ns_gym``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.models.base import ParamError
from agent.models.tabular import TabularState


@dataclass(frozen=True)
class NSGymSpec:
    """How one registered environment meets NS-Gym.

    * ``ids``: the gymnasium ids NS-Gym wraps into it (``get_agent(env_id)`` looks them up).
    * ``read(planning_env)``: its current parameters in the spec's ``params_from_dict`` form.
    * ``state(planning_env, obs_state)``: the planning state of our model (episode step from ``env.t``).
    * ``ahead(params, trend, steps)``: params moved ``steps`` steps along ``trend`` (change per step of each
      drifting key), kept in the valid range.
    * ``scalars(params)``: the drifting scalars by the keys a trend uses (``ahead`` and the drift estimator).
    * ``max_steps``: the time limit of the ids' gymnasium registration.
    * ``defaults``: the ids' default problem in ``params_from_dict`` form (what ``get_agent`` warms up on).
    """

    ids: tuple[str, ...]
    read: Callable[[Any], Mapping[str, Any]]
    state: Callable[[Any, Any], Any]
    ahead: Callable[[Any, Mapping[str, float], float], Any]
    scalars: Callable[[Any], dict[str, float]]
    max_steps: int
    defaults: Mapping[str, Any] = dataclasses.field(default_factory=dict)


def env_time(planning_env: Any) -> int:
    """Steps played so far in the episode (NS-Gym's wrapper counts them in ``t``)."""
    return int(getattr(planning_env, "t", 0))


# -- FrozenLake --------------------------------------------------------------------------------------


def lake_read(planning_env: Any) -> dict[str, Any]:
    """The map and the slip vector [intended, (a+1)%4, (a-1)%4] of an ``NSFrozenLakeWrapper``."""
    desc = planning_env.unwrapped.desc
    rows = ["".join(c.decode() if isinstance(c, bytes) else str(c) for c in row) for row in desc]
    return {"map": rows, "slip": [float(v) for v in planning_env.transition_prob]}


def cell_state(planning_env: Any, obs_state: Any) -> TabularState:
    """The cell the agent stands on and the moves made (tabular envs)."""
    return TabularState(int(obs_state), env_time(planning_env))


def slip_ahead(params: Any, trend: Mapping[str, float], steps: float) -> Any:
    """The slip vector after ``steps`` steps of ``trend["p"]`` on its first (intended-move) entry, clipped to
    [0, 1]; the other entries share 1 - p as they did (equally from p = 1), as NS-Gym's updates keep them."""
    dp = float(trend.get("p", 0.0))
    if dp == 0.0 or steps == 0:
        return params
    slip = params.slip
    p = min(1.0, max(0.0, slip[0] + dp * steps))
    rest = sum(slip[1:])
    others = [(1.0 - p) * q / rest for q in slip[1:]] if rest > 0 else [(1.0 - p) / (len(slip) - 1)] * (len(slip) - 1)
    return dataclasses.replace(params, slip=(p, *others))


def slip_scalars(params: Any) -> dict[str, float]:
    """The intended-move probability ``p``."""
    return {"p": float(params.slip[0])}


def cliff_read(planning_env: Any) -> dict[str, Any]:
    """The slip vector [a, (a+1)%4, (a-1)%4, (a+2)%4] of an ``NSCliffWalkingWrapper``."""
    return {"slip": [float(v) for v in planning_env.transition_prob]}


def bridge_read(planning_env: Any) -> dict[str, Any]:
    """The slip vector [a, (a+1)%4, (a-1)%4] of an ``NSBridgeWrapper`` in its uniform mode."""
    u = planning_env.unwrapped
    if getattr(u, "split_probs", False):
        raise ParamError("P_left", "NSBridgeWrapper's split mode (P_left / P_right) is not modelled; use uniform P")
    return {"slip": [float(v) for v in u.P]}


# -- CartPole ----------------------------------------------------------------------------------------

CARTPOLE_KEYS = ("gravity", "masscart", "masspole", "length", "force_mag", "tau")


def cartpole_read(planning_env: Any) -> dict[str, float]:
    """The six physical parameters of the wrapped ``CartPoleEnv`` (the derived masses follow from them)."""
    u = planning_env.unwrapped
    return {k: float(getattr(u, k)) for k in CARTPOLE_KEYS}


def cartpole_state(planning_env: Any, obs_state: Any) -> Any:
    """The exact float64 state of the planning env (the observation is its float32 rounding)."""
    from agent.models.cartpole import CartPoleState

    state = getattr(planning_env.unwrapped, "state", None)
    return CartPoleState(*np.asarray(obs_state if state is None else state, dtype=np.float64).tolist())


def cartpole_ahead(params: Any, trend: Mapping[str, float], steps: float) -> Any:
    """Every drifting parameter moved ``steps`` steps along its trend, kept at least 1 % of its value now."""
    moved = {}
    for k, d in trend.items():
        if k in CARTPOLE_KEYS and d != 0.0 and steps != 0:
            v = getattr(params, k)
            moved[k] = max(0.01 * v, v + d * steps)
    return dataclasses.replace(params, **moved) if moved else params


def cartpole_scalars(params: Any) -> dict[str, float]:
    """The six physical parameters."""
    return {k: float(getattr(params, k)) for k in CARTPOLE_KEYS}


LAKE = NSGymSpec(ids=("FrozenLake-v1",), read=lake_read, state=cell_state, ahead=slip_ahead,
                 scalars=slip_scalars, max_steps=100,
                 defaults={"map": ["SFFF", "FHFH", "FFFH", "HFFG"]})  # FrozenLake-v1's own 4x4 map
CARTPOLE = NSGymSpec(ids=("CartPole-v1",), read=cartpole_read, state=cartpole_state, ahead=cartpole_ahead,
                     scalars=cartpole_scalars, max_steps=500)

#: NS-Gym's cliff: its planning env is made with a 1000-step limit (gymnasium registers none).
CLIFF = NSGymSpec(ids=("CliffWalking-v1",), read=cliff_read, state=cell_state, ahead=slip_ahead,
                  scalars=slip_scalars, max_steps=1000)
BRIDGE = NSGymSpec(ids=("ns_gym/Bridge-v0",), read=bridge_read, state=cell_state, ahead=slip_ahead,
                   scalars=slip_scalars, max_steps=100)


# -- physics envs whose params are attributes of the unwrapped env (Acrobot, MountainCar) ------------


def attr_adapter(ids: tuple[str, ...], attrs: Mapping[str, str], max_steps: int, floor: float = 0.01) -> NSGymSpec:
    """The adapter of an env whose params are attributes of its unwrapped env (``attrs``: our key → NS-Gym's
    attribute name, e.g. ``link_mass_1`` → ``LINK_MASS_1``) and whose planning state is its ``state``. A
    drifting parameter moved ahead is kept at least ``floor`` times its value now."""

    def read(planning_env: Any) -> dict[str, float]:
        u = planning_env.unwrapped
        return {k: float(getattr(u, a)) for k, a in attrs.items()}

    def state(planning_env: Any, obs_state: Any) -> tuple[float, ...]:
        return tuple(np.asarray(planning_env.unwrapped.state, dtype=np.float64).tolist())

    def ahead(params: Any, trend: Mapping[str, float], steps: float) -> Any:
        moved = {k: max(floor * getattr(params, k), getattr(params, k) + d * steps)
                 for k, d in trend.items() if k in attrs and d != 0.0 and steps != 0}
        return dataclasses.replace(params, **moved) if moved else params

    def scalars(params: Any) -> dict[str, float]:
        return {k: float(getattr(params, k)) for k in attrs}

    return NSGymSpec(ids=ids, read=read, state=state, ahead=ahead, scalars=scalars, max_steps=max_steps)


_ACROBOT_KEYS = ("link_length_1", "link_length_2", "link_mass_1", "link_mass_2", "link_com_pos_1", "link_com_pos_2",
                 "link_moi", "dt")
ACROBOT = attr_adapter(("Acrobot-v1",), {k: "dt" if k == "dt" else k.upper() for k in _ACROBOT_KEYS}, max_steps=500)
MOUNTAINCAR = attr_adapter(("MountainCar-v0",), {"force": "force", "gravity": "gravity"}, max_steps=200)

_PENDULUM_KEYS = ("g", "m", "l", "dt", "max_speed", "max_torque")
PENDULUM = attr_adapter(("Pendulum-v1",), {k: k for k in _PENDULUM_KEYS}, max_steps=200)
#: gymnasium's MountainCarContinuous has no gravity attribute (a literal in its step): the spec's default stands.
_MCC_KEYS = ("power", "max_speed", "min_position", "max_position", "goal_position", "goal_velocity")
MOUNTAINCAR_CONTINUOUS = attr_adapter(("MountainCarContinuous-v0",), {k: k for k in _MCC_KEYS}, max_steps=999)


# -- MuJoCo tasks (NS-Gym's MujocoWrapper) --------------------------------------------------------------


def mujoco_read(planning_env: Any) -> dict[str, float]:
    """The torso's mass and the gravity's z magnitude of the planning env's ``MjModel`` (NS-Gym's ``torso_mass`` and
    ``gravity``); ``friction`` is not read (NS-Gym changes the floor's alone), the spec's default stands."""
    model = planning_env.unwrapped.model
    return {"torso_mass": float(model.body_mass[model.body("torso").id]), "gravity": float(-model.opt.gravity[2])}


def mujoco_state(planning_env: Any, obs_state: Any) -> Any:
    """The planning state of the planning env's ``MjData`` (:meth:`agent.models.mujoco_task.MujocoTask.
    state_from_data`: its physics, and the body position and contact forces the step left)."""
    from agent.models.mujoco_model import base_task

    u = planning_env.unwrapped
    return base_task(u.spec.id if u.spec is not None else "Ant-v5").state_from_data(u.data)


def mujoco_ahead(params: Any, trend: Mapping[str, float], steps: float) -> Any:
    """The torso mass and gravity moved ``steps`` steps along their trends, kept at least 1 % of their value now."""
    moved = {k: max(0.01 * getattr(params, k), getattr(params, k) + d * steps)
             for k, d in trend.items() if k in ("torso_mass", "gravity") and d != 0.0 and steps != 0}
    return dataclasses.replace(params, **moved) if moved else params


def mujoco_scalars(params: Any) -> dict[str, float]:
    return {"torso_mass": float(params.torso_mass), "gravity": float(params.gravity)}


ANT = NSGymSpec(ids=("Ant-v5",), read=mujoco_read, state=mujoco_state, ahead=mujoco_ahead, scalars=mujoco_scalars,
                max_steps=1000)

__all__ = ["ACROBOT", "ANT", "BRIDGE", "CARTPOLE", "CARTPOLE_KEYS", "CLIFF", "LAKE", "MOUNTAINCAR",
           "MOUNTAINCAR_CONTINUOUS", "PENDULUM", "NSGymSpec", "attr_adapter", "env_time"]
