"""MountainCar-v0 as a compiled model: gymnasium's ``MountainCarEnv.step`` over a params array.

Parameters ``force`` and ``gravity`` (gymnasium's attributes), and the track's constants. Reward −1 per
step; the episode ends on reaching ``goal_position`` (200 steps in gymnasium's registration).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from agent.models.base import check_real
from agent.models.compiled import CompiledModel, Dynamics

MAX_STEPS = 200


@dataclass(frozen=True)
class MountainCarParams:
    """gymnasium's attributes. ``force`` and ``gravity`` are what changes; the track is fixed by default."""

    force: float = 0.001
    gravity: float = 0.0025
    max_speed: float = 0.07
    goal_position: float = 0.5

    def __post_init__(self) -> None:
        for name, lo, hi in (("force", 0.0, 1.0), ("gravity", 0.0, 1.0), ("max_speed", 0.0, 10.0),
                             ("goal_position", -1.2, 0.6)):
            object.__setattr__(self, name, check_real(name, getattr(self, name), lo, hi, lo_open=True))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """The kernel's params array: force, gravity, min and max position, max speed, goal, goal velocity."""
        return np.array([self.force, self.gravity, -1.2, 0.6, self.max_speed, self.goal_position, 0.0])


class MountainCarState(NamedTuple):
    position: float
    velocity: float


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
