"""Pendulum-v1 as a compiled model with a continuous action: gymnasium's ``PendulumEnv.step`` over a params array.

Parameters: gymnasium's attributes ``g``, ``m``, ``l``, ``dt``, ``max_speed`` and ``max_torque``. The state is
``(θ, θ̇)``; the observation a policy sees is ``(cos θ, sin θ, θ̇)``. The action is a torque (an array of one), clipped to
``±max_torque``; the reward is ``−(θ² + 0.1·θ̇² + 0.001·u²)`` (θ normalised to [−π, π)). The episode never
terminates (200 steps in gymnasium's registration).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from agent.models.continuous import BoxDynamics
from agent.models.control_params import PendulumParams

__all__ = ["DYNAMICS", "MAX_STEPS", "PendulumParams", "initial", "observe", "step", "terminal"]

MAX_STEPS = 200

@njit(cache=True)
def step(fp, s, action, out):  # pragma: no cover (compiled)
    """One gymnasium Pendulum step from ``s`` with the torque ``action[0]`` into ``out``; returns the reward."""
    g, m, length, dt, max_speed, max_torque = fp[0], fp[1], fp[2], fp[3], fp[4], fp[5]
    u = min(max(action[0], -max_torque), max_torque)
    th, thdot = s[0], s[1]
    norm = ((th + math.pi) % (2.0 * math.pi)) - math.pi
    cost = norm * norm + 0.1 * thdot * thdot + 0.001 * u * u
    thdot = thdot + (3.0 * g / (2.0 * length) * math.sin(th) + 3.0 / (m * length * length) * u) * dt
    thdot = min(max(thdot, -max_speed), max_speed)
    out[0] = th + thdot * dt
    out[1] = thdot
    return -cost


@njit(cache=True)
def observe(s, out):  # pragma: no cover (compiled)
    """gymnasium's observation of ``s``: ``(cos θ, sin θ, θ̇)``."""
    out[0] = math.cos(s[0])
    out[1] = math.sin(s[0])
    out[2] = s[1]


def initial(rng: np.random.Generator) -> np.ndarray:
    """gymnasium's start: θ uniform in [−π, π], θ̇ uniform in [−1, 1]."""
    return rng.uniform(low=[-math.pi, -1.0], high=[math.pi, 1.0])


@njit(cache=True)
def terminal(fp, s):  # pragma: no cover (compiled)
    """Pendulum never ends early."""
    return False


#: Pendulum's functions; the torque box is the default ``max_torque``'s (the policy's; the step clips to the params').
DYNAMICS = BoxDynamics("pendulum", step, observe, terminal, initial, state_dim=2, obs_dim=3, low=(-2.0,), high=(2.0,),
                       max_steps=MAX_STEPS)
