"""MountainCar-v0 as a compiled model: gymnasium's ``MountainCarEnv.step`` over a params array.

Parameters ``force`` and ``gravity`` (gymnasium's attributes), and the track's constants. Reward −1 per
step; the episode ends on reaching ``goal_position`` (200 steps in gymnasium's registration).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from agent.models.compiled import CompiledModel, Dynamics
from agent.models.control_params import MOUNTAINCAR_STEPS as MAX_STEPS
from agent.models.control_params import MountainCarParams, MountainCarState

__all__ = ["DYNAMICS", "MAX_STEPS", "MountainCarParams", "MountainCarState", "features", "initial", "make_model",
           "step"]


@njit(cache=True)
def step(fp, s, a, out):  # pragma: no cover (compiled)
    """One gymnasium MountainCar step from ``s`` with action ``a`` into ``out``: ``(reward, terminated)``."""
    position = s[0]
    velocity = s[1]
    velocity += (a - 1) * fp[0] + math.cos(3 * position) * (-fp[1])
    velocity = min(max(velocity, -fp[4]), fp[4])
    position += velocity
    position = min(max(position, fp[2]), fp[3])
    if position == fp[2] and velocity < 0:
        velocity = 0.0
    out[0] = position
    out[1] = velocity
    return -1.0, position >= fp[5] and velocity >= fp[6]


@njit(cache=True)
def features(s, out):  # pragma: no cover (compiled)
    """The stale Q's input: position, and velocity scaled by 10 (both then of order 1)."""
    out[0] = s[0]
    out[1] = s[1] * 10.0


def initial(fp: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """gymnasium's start: position uniform in [−0.6, −0.4], velocity 0."""
    return np.array([rng.uniform(low=-0.6, high=-0.4), 0])


DYNAMICS = Dynamics(name="mountaincar", step=step, initial=initial, dim=2, n_actions=3, max_steps=MAX_STEPS,
                    features=features, n_features=2, state_type=MountainCarState)


def make_model(params: MountainCarParams | None = None, max_steps: int | None = None) -> CompiledModel:
    """The MountainCar model at ``params`` (default gymnasium's)."""
    params = params or MountainCarParams()
    return CompiledModel(DYNAMICS, params, params.as_array(), max_steps)
