"""MountainCarContinuous-v0 as a compiled model: gymnasium's ``Continuous_MountainCarEnv.step`` over a params array.

Parameters: gymnasium's attributes ``power``, ``max_speed``, ``min_position``, ``max_position``, ``goal_position``
and ``goal_velocity``, and ``gravity``, the hill's pull (a literal 0.0025 in gymnasium's step). The state is
``(position, velocity)`` and is also the observation. The action is a force (an array of one), clipped to [−1, 1];
the reward is 100 on reaching the goal minus ``0.1·action²`` of the action as given (gymnasium charges the
unclipped action). The episode terminates at ``position ≥ goal_position`` with ``velocity ≥ goal_velocity``
(:func:`terminal`); gymnasium's registration truncates it at 999 steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from agent.models.continuous import BoxDynamics
from agent.models.control_params import MountainCarContinuousParams

__all__ = ["DYNAMICS", "MAX_STEPS", "MountainCarContinuousParams", "initial", "observe", "step", "terminal"]

MAX_STEPS = 999

@njit(cache=True)
def step(fp, s, action, out):  # pragma: no cover (compiled)
    """One gymnasium MountainCarContinuous step from ``s`` with the force ``action[0]`` into ``out``; returns the
    reward (100 where ``out`` is :func:`terminal`, less 0.1 times the unclipped action squared)."""
    power, gravity, max_speed, min_position, max_position, goal_position, goal_velocity = (
        fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6])
    force = min(max(action[0], -1.0), 1.0)
    position, velocity = s[0], s[1]
    velocity = velocity + force * power - gravity * math.cos(3.0 * position)
    velocity = min(max(velocity, -max_speed), max_speed)
    position = min(max(position + velocity, min_position), max_position)
    if position == min_position and velocity < 0.0:
        velocity = 0.0
    out[0] = position
    out[1] = velocity
    reward = 100.0 if position >= goal_position and velocity >= goal_velocity else 0.0
    return reward - action[0] * action[0] * 0.1


@njit(cache=True)
def terminal(fp, s):  # pragma: no cover (compiled)
    """Whether ``s`` ends the episode: at or past the goal, at least as fast as ``goal_velocity``."""
    return s[0] >= fp[5] and s[1] >= fp[6]


@njit(cache=True)
def observe(s, out):  # pragma: no cover (compiled)
    """gymnasium's observation of ``s``: the state itself, ``(position, velocity)``."""
    out[0] = s[0]
    out[1] = s[1]


def initial(rng: np.random.Generator) -> np.ndarray:
    """gymnasium's start: position uniform in [−0.6, −0.4], velocity 0."""
    return np.array([rng.uniform(low=-0.6, high=-0.4), 0.0])


#: MountainCarContinuous's functions: a force in [−1, 1].
DYNAMICS = BoxDynamics("mountaincar_continuous", step, observe, terminal, initial, state_dim=2, obs_dim=2, low=(-1.0,),
                       high=(1.0,), max_steps=MAX_STEPS)
