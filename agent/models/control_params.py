"""The params and states of the compiled classic-control models (Acrobot, MountainCar, Pendulum,
MountainCarContinuous), without numba: what the
registry needs to list their ``--set`` keys, kept apart from the compiled functions (:mod:`agent.models.acrobot`,
:mod:`agent.models.mountaincar`) so that a command that only lists or validates does not import numba."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from agent.models.base import ParamError, check_real

ACROBOT_STEPS = 500
GRAVITY = 9.8
#: gymnasium's AVAIL_TORQUE: action 0, 1, 2 apply −1, 0, +1.
TORQUES = (-1.0, 0.0, 1.0)

_BOUNDS = (
    ("link_length_1", 0.0, 100.0),
    ("link_length_2", 0.0, 100.0),
    ("link_mass_1", 0.0, 1e3),
    ("link_mass_2", 0.0, 1e3),
    ("link_com_pos_1", 0.0, 100.0),
    ("link_com_pos_2", 0.0, 100.0),
    ("link_moi", 0.0, 1e3),
    ("dt", 0.0, 1.0),
    ("max_vel_1", 0.0, 1e3),
    ("max_vel_2", 0.0, 1e3),
)


@dataclass(frozen=True)
class AcrobotParams:
    """gymnasium's constants (its attribute names in lower case). Validated on construction."""

    link_length_1: float = 1.0
    link_length_2: float = 1.0
    link_mass_1: float = 1.0
    link_mass_2: float = 1.0
    link_com_pos_1: float = 0.5
    link_com_pos_2: float = 0.5
    link_moi: float = 1.0
    dt: float = 0.2
    max_vel_1: float = 4 * math.pi
    max_vel_2: float = 9 * math.pi

    def __post_init__(self) -> None:
        for name, lo, hi in _BOUNDS:
            object.__setattr__(self, name, check_real(name, getattr(self, name), lo, hi, lo_open=True))

    def to_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}  # asdict deep-copies: slower

    def as_array(self) -> np.ndarray:
        """The kernel's params array: m1, m2, l1, lc1, lc2, I, dt, max_vel_1, max_vel_2."""
        return np.array([self.link_mass_1, self.link_mass_2, self.link_length_1, self.link_com_pos_1,
                         self.link_com_pos_2, self.link_moi, self.dt, self.max_vel_1, self.max_vel_2])


#: gymnasium's attribute of each params field (``dt`` is in lower case there, the constants in upper case).
GYM_ATTRS = {name: "dt" if name == "dt" else name.upper() for name, _, _ in _BOUNDS}


class AcrobotState(NamedTuple):
    theta1: float
    theta2: float
    dtheta1: float
    dtheta2: float


MOUNTAINCAR_STEPS = 200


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
        return {name: getattr(self, name) for name in self.__dataclass_fields__}  # asdict deep-copies: slower

    def as_array(self) -> np.ndarray:
        """The kernel's params array: force, gravity, min and max position, max speed, goal, goal velocity."""
        return np.array([self.force, self.gravity, -1.2, 0.6, self.max_speed, self.goal_position, 0.0])


class MountainCarState(NamedTuple):
    position: float
    velocity: float


_PENDULUM_BOUNDS = (("g", 0.0, 1e3), ("m", 0.0, 1e3), ("l", 0.0, 1e3), ("dt", 0.0, 1.0), ("max_speed", 0.0, 1e3),
           ("max_torque", 0.0, 1e3))


@dataclass(frozen=True)
class PendulumParams:
    """gymnasium's Pendulum constants (its attribute names). Validated on construction."""

    g: float = 10.0
    m: float = 1.0
    l: float = 1.0  # noqa: E741 (gymnasium's name)
    dt: float = 0.05
    max_speed: float = 8.0
    max_torque: float = 2.0

    def __post_init__(self) -> None:
        for name, lo, hi in _PENDULUM_BOUNDS:
            object.__setattr__(self, name, check_real(name, getattr(self, name), lo, hi, lo_open=True))

    def as_array(self) -> np.ndarray:
        """The kernel's params array, in the fields' order."""
        return np.array([self.g, self.m, self.l, self.dt, self.max_speed, self.max_torque])

    def to_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


_MCC_BOUNDS = (("power", 0.0, 1.0, True), ("gravity", 0.0, 1.0, False), ("max_speed", 0.0, 10.0, True),
           ("min_position", -10.0, 10.0, False), ("max_position", -10.0, 10.0, False),
           ("goal_position", -10.0, 10.0, False), ("goal_velocity", -10.0, 10.0, False))


@dataclass(frozen=True)
class MountainCarContinuousParams:
    """gymnasium's MountainCarContinuous constants (its attribute names). Validated on construction: each in its
    range, and ``min_position < goal_position ≤ max_position``."""

    power: float = 0.0015
    gravity: float = 0.0025
    max_speed: float = 0.07
    min_position: float = -1.2
    max_position: float = 0.6
    goal_position: float = 0.45
    goal_velocity: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi, lo_open in _MCC_BOUNDS:
            object.__setattr__(self, name, check_real(name, getattr(self, name), lo, hi, lo_open=lo_open))
        if not self.min_position < self.goal_position <= self.max_position:
            raise ParamError("goal_position", f"{self.goal_position!r} is outside the accepted range "
                                              f"({self.min_position}, {self.max_position}] (min_position, "
                                              "max_position]")

    def to_dict(self) -> dict[str, float]:
        """The fields by name (gymnasium's attributes)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    def as_array(self) -> np.ndarray:
        """The kernel's params array, in the fields' order."""
        return np.array([self.power, self.gravity, self.max_speed, self.min_position, self.max_position,
                         self.goal_position, self.goal_velocity])
