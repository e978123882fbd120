"""Environments with a box action as registered specs: :func:`box_spec` (compiled models), :func:`mujoco_spec`
(MuJoCo tasks over ``mujoco``), and the built-in Pendulum, MountainCarContinuous and Ant.

A box-action spec is an :class:`~agent.envs.spec.EnvSpec` whose ``box`` (:class:`BoxSpec`) names its stale policy (a
SAC's actor and critic, :mod:`agent.policies.sb3`, or a PPO's actor and value, :mod:`agent.policies.ppo`) and the
search's settings (:class:`~agent.search.types.ContinuousConfig`). Its model is a
:class:`~agent.models.continuous.BoxModel` searched by :class:`~agent.search.continuous.ContinuousSearch` (its world
gymnasium's env with the params set as attributes, or the model), or a :class:`~agent.models.mujoco_model.
MujocoModel` searched by :class:`~agent.search.batched.BatchedSearch`. ``evaluate``, ``select-alpha``, the α sweep,
the daemon and the NS-Gym agent read ``spec.box`` where they would read a discrete spec's stale Q.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.envs import nsgym
from agent.envs.spec import (
    WHOLE_EPISODE,
    DriftPreset,
    EnvSpec,
    EstimationSpec,
    Preset,
    StaleQSpec,
    WireCodec,
    number_params,
)
from agent.models.base import ParamError
from agent.search.types import ContinuousConfig


@dataclass(frozen=True)
class BoxSpec:
    """What a box-action environment plans with: ``policy``, the stale policy's checkpoint (what
    :func:`agent.policies.sb3.stale_policy` reads: an ``.npz``, an SB3 SAC or PPO ``.zip``, or the stem of one shipped
    in ``agent/checkpoints/``), and ``config``, the search's rollouts."""

    policy: str
    config: ContinuousConfig = field(default_factory=ContinuousConfig)


#: A box-action model's defaults: α = 0.5 (on Pendulum's tuning seed the sweep chose 0.5 or 0.75 and played the same
#: returns as 0.5, after 3 s of sweeping; docs/continuous.md). Its α sweep (``--alpha auto``, a change in the daemon
#: with ``alpha="auto"``): five α, each scored by 3 simulated episodes of at most 200 steps searched at 50 candidates
#: a decision, one α after another (the episodes of different α cannot share a search: their candidates differ).
BOX_PRESET = Preset(sweep_score="episodes", sweep_grid=(0.0, 0.25, 0.5, 0.75, 1.0), sweep_iterations=50,
                    sweep_episodes=3, sweep_horizon=200, alpha=0.5, drift=DriftPreset(alpha=0.5))


def box_spec(name: str, dynamics: Callable[[], Any], params: type, *, policy: str, gym_id: str | None = None,
             config: ContinuousConfig | None = None, module: str | None = None, **fields: Any) -> EnvSpec:
    """An :class:`EnvSpec` for the box-action ``dynamics`` (a function returning a
    :class:`~agent.models.continuous.BoxDynamics`, called when a model is first built) with the params dataclass
    ``params`` (``as_array()``: the compiled functions' ``fp``; ``to_dict()``). ``policy``: the stale policy's
    checkpoint (:class:`BoxSpec`). ``gym_id``: the gymnasium env whose unwrapped attributes are the params and whose
    ``state`` is the model's: the world (without one, episodes are played in the model). Other ``fields`` go to the
    EnvSpec."""
    if not (dataclasses.is_dataclass(params) and hasattr(params, "to_dict")):
        raise ParamError("params", f"{getattr(params, '__name__', params)!r}: expected a dataclass with to_dict()")
    dyn = functools.cache(dynamics)
    box = BoxSpec(policy, config or ContinuousConfig())

    def model(values: Any, max_steps: int | None = None) -> Any:
        from agent.models.continuous import BoxModel

        return BoxModel(dyn(), values, values.as_array(), max_steps)

    def world(values: Any) -> Any:
        if gym_id is None:
            from agent.worlds.model_world import ModelWorld

            return ModelWorld(model, values)
        from agent.worlds.control import AttrWorld

        return AttrWorld(gym_id, values, _array_state, max_steps=dyn().max_steps)

    def search(m: Any, _config: Any) -> Any:
        from agent.search.continuous import ContinuousSearch

        return ContinuousSearch(m, box.config)

    model.__module__ = module or sys._getframe(1).f_globals.get("__name__", __name__)
    fields.setdefault("wire", WireCodec(decode_observation=lambda m, obs, step: m.make_state(obs)))
    fields.setdefault("best", BOX_PRESET)
    fields.setdefault("stale_q", StaleQSpec(encoding="box-policy", checkpoint=policy))
    return EnvSpec(name=name, set_keys=tuple(f.name for f in dataclasses.fields(params)),
                   params=lambda sets: number_params(params, sets), model=model, world=world, search=search,
                   box=box, **fields)


#: The observation's numbers a MuJoCo spec's ``State`` carries (the wire's limit is 64; the Ant's first 64 are its 27
#: positions and velocities, then contact forces): the agent plans from the snapshot, the whole state.
WIRE_OBS = 64


def mujoco_spec(name: str, env_id: str, *, policy: str, config: ContinuousConfig | None = None,
                module: str | None = None, **fields: Any) -> EnvSpec:
    """An :class:`EnvSpec` for gymnasium's MuJoCo task ``env_id`` over ``mujoco`` itself
    (:class:`~agent.models.mujoco_model.MujocoModel`; params :class:`~agent.models.mujoco_params.MujocoParams`): its
    search steps the candidates' rollouts in lockstep (:class:`~agent.search.batched.BatchedSearch`), its episodes
    are played in the model (step for step gymnasium's env, ``tests/unit/models/test_mujoco_task.py``), and its
    planning state travels as the wire's snapshot (the observation leaves out the body's position)."""
    from agent.models.mujoco_params import MujocoParams

    box = BoxSpec(policy, config or ContinuousConfig())

    def model(values: Any, max_steps: int | None = None) -> Any:
        from agent.models.mujoco_model import MujocoModel

        return MujocoModel(name, env_id, values, max_steps)

    def world(values: Any) -> Any:
        from agent.worlds.model_world import ModelWorld

        return ModelWorld(model, values)

    def search(m: Any, _config: Any) -> Any:
        from agent.search.batched import BatchedSearch

        return BatchedSearch(m, box.config)

    model.__module__ = module or sys._getframe(1).f_globals.get("__name__", __name__)
    fields.setdefault("wire", WireCodec(encode_observation=lambda m, w: m.observe(w.state)[:WIRE_OBS].tolist(),
                                        encode_snapshot=lambda m, w: [float(v) for v in w.state],
                                        decode_snapshot=lambda m, snap, step: m.make_state(snap)))
    fields.setdefault("best", BOX_PRESET)
    fields.setdefault("stale_q", StaleQSpec(encoding="box-policy", checkpoint=policy))
    return EnvSpec(name=name, set_keys=tuple(f.name for f in dataclasses.fields(MujocoParams)),
                   params=lambda sets: number_params(MujocoParams, sets), model=model, world=world, search=search,
                   box=box, **fields)


def _array_state(*values: float) -> np.ndarray:
    return np.array(values, dtype=np.float64)


def _mountaincar() -> Any:
    from agent.models.mountaincar_continuous import DYNAMICS

    return DYNAMICS


def _pendulum() -> Any:
    from agent.models.pendulum import DYNAMICS

    return DYNAMICS


#: MountainCarContinuous: its goal (+100) is hundreds of steps away and its action costs come every step, so at the
#: critic's γ = 0.99 standing still is worth more than the goal; the search plays each candidate's rollout to the
#: episode's end, undiscounted: the run's own return, exactly. α = 0: mixed with the discounted critic, the search
#: scored below the stale policy on the tuning seed (docs/continuous.md); the sweep's episodes are whole ones.
MOUNTAINCAR_CONFIG = ContinuousConfig(depth=1000, gamma=1.0)
MOUNTAINCAR_PRESET = dataclasses.replace(BOX_PRESET, alpha=0.0, sweep_horizon=WHOLE_EPISODE,
                                         drift=DriftPreset(alpha=0.0))

#: The Ant's rollouts: 10 steps of the stale policy, 16 candidates in lockstep between looks at the clock (a decision
#: of 16 candidates takes 32–45 ms on these 2-core machines, 87 % of it in ``mj_step``). Its stale policy is the
#: competition template's PPO, and α = 0: on the tuning seed (7; 4 episodes of 300 steps, 16 candidates) the PPO's
#: search scored above the SAC's on every cell, and α = 0 above 0.5 and 0.75 (docs/continuous.md); a sweep at the
#: box preset's 50 candidates would take minutes, so ``--alpha auto`` sweeps at 16 candidates, 100-step episodes.
ANT_DEPTH, ANT_CHUNK = 10, 16
ANT_PRESET = dataclasses.replace(BOX_PRESET, alpha=0.0, sweep_iterations=16, sweep_horizon=100,
                                 drift=DriftPreset(alpha=0.0))


def _specs() -> tuple[EnvSpec, ...]:
    from agent.models.control_params import MountainCarContinuousParams, PendulumParams

    pendulum = box_spec(
        "pendulum", _pendulum, PendulumParams, policy="sac_pendulum", gym_id="Pendulum-v1",
        summary="Pendulum-v1 (gymnasium's physics, compiled), a torque in [-2, 2]; mass, length, gravity and dt change",
        example_change={"m": "2"}, nsgym=nsgym.PENDULUM, module=__name__,
        estimation=EstimationSpec(noise_keys={"g": (1e-3, 1e3), "m": (1e-3, 1e3), "l": (1e-3, 1e3)},
                                  example_sigma={"m": 0.05}))
    mountaincar = box_spec(
        "mountaincar_continuous", _mountaincar, MountainCarContinuousParams, policy="sac_mountaincar_continuous",
        summary="MountainCarContinuous-v0 (gymnasium's physics, compiled; played in the model, which has gravity), a "
                "force in [-1, 1]; power and gravity change",
        example_change={"power": "0.0009"}, config=MOUNTAINCAR_CONFIG, best=MOUNTAINCAR_PRESET,
        nsgym=nsgym.MOUNTAINCAR_CONTINUOUS, module=__name__,
        estimation=EstimationSpec(noise_keys={"power": (1e-6, 1.0), "gravity": (1e-6, 1.0)},
                                  example_sigma={"power": 0.00005}))
    ant = mujoco_spec(
        "ant", "Ant-v5", policy="ppo_ant", config=ContinuousConfig(depth=ANT_DEPTH, chunk=ANT_CHUNK),
        summary="Ant-v5 over mujoco (gymnasium's task, step for step), 8 torques; torso mass, gravity and friction "
                "change; the stale policy is the AAMAS 2026 competition template's PPO",
        example_change={"torso_mass": "0.65"}, best=ANT_PRESET, nsgym=nsgym.ANT, module=__name__,
        estimation=EstimationSpec(noise_keys={"torso_mass": (1e-3, 1e3), "gravity": (0.0, 1e3)},
                                  example_sigma={"torso_mass": 0.01}))
    return (pendulum, mountaincar, ant)


SPECS: tuple[EnvSpec, ...] = _specs()


__all__ = ["BOX_PRESET", "SPECS", "BoxSpec", "box_spec", "mujoco_spec"]
