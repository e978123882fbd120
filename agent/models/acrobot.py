"""Acrobot-v1 as a compiled model: gymnasium's ``AcrobotEnv`` physics (the "book" dynamics, RK4 over one
``dt``), operation for operation, over a params array.

Every constant of gymnasium's env is a parameter (``LINK_MASS_1`` is ``link_mass_1`` and so on). As in
gymnasium, ``link_length_2`` only draws the second link: the dynamics and the goal test do not use it.
Gravity is gymnasium's 9.8 (not an attribute of its env). Reward −1 per step, 0 on the step that reaches
the goal (the free end above the bar by one link length); 500 steps.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from agent.models.compiled import CompiledModel, Dynamics
from agent.models.control_params import ACROBOT_STEPS as MAX_STEPS
from agent.models.control_params import GRAVITY, GYM_ATTRS, TORQUES, AcrobotParams, AcrobotState

__all__ = ["DYNAMICS", "GRAVITY", "GYM_ATTRS", "MAX_STEPS", "TORQUES", "AcrobotParams", "AcrobotState", "features",
           "initial", "make_model", "step"]


@njit(cache=True, inline="always")
def _dsdt(fp, th1, th2, dth1, dth2, a, out):  # pragma: no cover (compiled)
    """gymnasium's ``_dsdt`` (book dynamics) into ``out[0:4]``."""
    m1 = fp[0]
    m2 = fp[1]
    l1 = fp[2]
    lc1 = fp[3]
    lc2 = fp[4]
    i1 = fp[5]
    i2 = fp[5]
    g = GRAVITY
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * math.cos(th2)) + i1 + i2
    d2 = m2 * (lc2**2 + l1 * lc2 * math.cos(th2)) + i2
    phi2 = m2 * lc2 * g * math.cos(th1 + th2 - math.pi / 2.0)
    phi1 = (-m2 * l1 * lc2 * dth2**2 * math.sin(th2) - 2 * m2 * l1 * lc2 * dth2 * dth1 * math.sin(th2)
            + (m1 * lc1 + m2 * l1) * g * math.cos(th1 - math.pi / 2) + phi2)
    ddth2 = (a + d2 / d1 * phi1 - m2 * l1 * lc2 * dth1**2 * math.sin(th2) - phi2) / (m2 * lc2**2 + i2 - d2**2 / d1)
    ddth1 = -(d2 * ddth2 + phi1) / d1
    out[0] = dth1
    out[1] = dth2
    out[2] = ddth1
    out[3] = ddth2


@njit(cache=True, inline="always")
def _wrap(x, m, big):  # pragma: no cover (compiled)
    diff = big - m
    while x > big:
        x = x - diff
    while x < m:
        x = x + diff
    return x


@njit(cache=True)
def step(fp, s, a, out):  # pragma: no cover (compiled)
    """One gymnasium Acrobot step from ``s`` with action ``a`` into ``out``: ``(reward, terminated)``."""
    torque = -1.0 if a == 0 else (0.0 if a == 1 else 1.0)
    dt = fp[6]
    dt2 = dt / 2.0
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    _dsdt(fp, s[0], s[1], s[2], s[3], torque, k1)
    _dsdt(fp, s[0] + dt2 * k1[0], s[1] + dt2 * k1[1], s[2] + dt2 * k1[2], s[3] + dt2 * k1[3], torque, k2)
    _dsdt(fp, s[0] + dt2 * k2[0], s[1] + dt2 * k2[1], s[2] + dt2 * k2[2], s[3] + dt2 * k2[3], torque, k3)
    _dsdt(fp, s[0] + dt * k3[0], s[1] + dt * k3[1], s[2] + dt * k3[2], s[3] + dt * k3[3], torque, k4)
    for i in range(4):
        out[i] = s[i] + dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
    out[0] = _wrap(out[0], -math.pi, math.pi)
    out[1] = _wrap(out[1], -math.pi, math.pi)
    out[2] = min(max(out[2], -fp[7]), fp[7])
    out[3] = min(max(out[3], -fp[8]), fp[8])
    terminated = -math.cos(out[0]) - math.cos(out[1] + out[0]) > 1.0
    return (0.0 if terminated else -1.0), terminated


@njit(cache=True)
def features(s, out):  # pragma: no cover (compiled)
    """gymnasium's observation: cos θ1, sin θ1, cos θ2, sin θ2, dθ1, dθ2."""
    out[0] = math.cos(s[0])
    out[1] = math.sin(s[0])
    out[2] = math.cos(s[1])
    out[3] = math.sin(s[1])
    out[4] = s[2]
    out[5] = s[3]


def initial(fp: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """gymnasium's start: each of the 4 components uniform in [−0.1, 0.1], as float32."""
    return rng.uniform(low=-0.1, high=0.1, size=(4,)).astype(np.float32)


DYNAMICS = Dynamics(name="acrobot", step=step, initial=initial, dim=4, n_actions=3, max_steps=MAX_STEPS,
                    features=features, n_features=6, state_type=AcrobotState)


def make_model(params: AcrobotParams | None = None, max_steps: int | None = None) -> CompiledModel:
    """The Acrobot model at ``params`` (default gymnasium's)."""
    params = params or AcrobotParams()
    return CompiledModel(DYNAMICS, params, params.as_array(), max_steps)
