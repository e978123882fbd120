"""CartPole as a pure, re-parameterisable model (gymnasium CartPole-v1 physics, Euler integrator).

The arithmetic follows gymnasium's ``CartPoleEnv.step`` operation for operation so that a model
trajectory is bit-identical to the world's. Unlike the paper's code, ``total_mass`` and
``polemass_length`` are derived from the other parameters, so changing the pole mass changes them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from agent.models.base import check_real, start_rng

#: Episode length used by the paper's experiments (``max_episode_steps=2500``); +1 reward per step.
MAX_STEPS = 2500
X_THRESHOLD = 2.4
THETA_THRESHOLD = 12 * 2 * math.pi / 360


#: Accepted range (lo, hi] of each physical parameter.
_BOUNDS = (
    ("gravity", 0.0, 1e4),
    ("masscart", 0.0, 1e4),
    ("masspole", 0.0, 1e4),
    ("length", 0.0, 1e3),
    ("force_mag", 0.0, 1e5),
    ("tau", 0.0, 1.0),
)


@dataclass(frozen=True)
class CartPoleParams:
    """Physical parameters. Validated on construction; derived masses are properties."""

    gravity: float = 9.8
    masscart: float = 1.0
    masspole: float = 0.1
    length: float = 0.5
    force_mag: float = 10.0
    tau: float = 0.02

    def __post_init__(self) -> None:
        for name, lo, hi in _BOUNDS:
            v = getattr(self, name)
            if type(v) is not float or not lo < v <= hi:  # NaN fails the comparison too
                object.__setattr__(self, name, check_real(name, v, lo, hi, lo_open=True))

    @property
    def total_mass(self) -> float:
        return self.masspole + self.masscart

    @property
    def polemass_length(self) -> float:
        return self.masspole * self.length

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    def as_array(self) -> np.ndarray:
        """Packed float64 vector for the compiled kernels (layout of :data:`PARAM_LAYOUT`)."""
        return np.array(
            [
                self.gravity,
                self.masspole,
                self.total_mass,
                self.length,
                self.polemass_length,
                self.force_mag,
                self.tau,
                X_THRESHOLD,
                THETA_THRESHOLD,
            ],
            dtype=np.float64,
        )


PARAM_LAYOUT = (
    "gravity",
    "masspole",
    "total_mass",
    "length",
    "polemass_length",
    "force_mag",
    "tau",
    "x_threshold",
    "theta_threshold",
)


class CartPoleState(NamedTuple):
    x: float
    x_dot: float
    theta: float
    theta_dot: float


def initial(params: CartPoleParams, rng: np.random.Generator) -> CartPoleState:
    """Start state as gymnasium samples it: each component uniform in [-0.05, 0.05]."""
    s = rng.uniform(low=-0.05, high=0.05, size=(4,))
    return CartPoleState(*(float(v) for v in s))


def step(
    params: CartPoleParams, state: CartPoleState, action: int, rng: np.random.Generator | None = None
) -> tuple[CartPoleState, float, bool]:
    """One Euler step. Deterministic (``rng`` unused). Reward is 1 for every step, as in the paper."""
    x, x_dot, theta, theta_dot = state
    force = params.force_mag if action == 1 else -params.force_mag
    costheta = math.cos(theta)
    sintheta = math.sin(theta)
    total_mass = params.total_mass
    polemass_length = params.polemass_length
    temp = (force + polemass_length * (theta_dot * theta_dot) * sintheta) / total_mass
    thetaacc = (params.gravity * sintheta - costheta * temp) / (
        params.length * (4.0 / 3.0 - params.masspole * (costheta * costheta) / total_mass)
    )
    xacc = temp - polemass_length * thetaacc * costheta / total_mass
    x = x + params.tau * x_dot
    x_dot = x_dot + params.tau * xacc
    theta = theta + params.tau * theta_dot
    theta_dot = theta_dot + params.tau * thetaacc
    terminated = x < -X_THRESHOLD or x > X_THRESHOLD or theta < -THETA_THRESHOLD or theta > THETA_THRESHOLD
    return CartPoleState(x, x_dot, theta, theta_dot), 1.0, terminated


class CartPoleModel:
    """A :class:`~agent.models.base.Model` bound to one params value."""

    name = "cartpole"
    n_actions = 2
    max_steps = MAX_STEPS

    def __init__(self, params: CartPoleParams) -> None:
        self.params = params

    def initial(self, rng: np.random.Generator | None) -> CartPoleState:
        return initial(self.params, start_rng(rng))

    def step(self, state: CartPoleState, action: int, rng: np.random.Generator) -> tuple:
        return step(self.params, state, action, rng)

    def key(self, state: CartPoleState) -> CartPoleState:
        return state

    def state_vector(self, state: CartPoleState) -> np.ndarray:
        return np.asarray(state, dtype=np.float64)

    def margin(self, state: CartPoleState) -> float:
        """How far ``state`` is from ending the episode: 1 upright at the centre, 0 at a failure bound
        (the nearer of the cart position and the pole angle). The α sweep weights rewards by it."""
        return max(0.0, 1.0 - max(abs(state.x) / X_THRESHOLD, abs(state.theta) / THETA_THRESHOLD))
