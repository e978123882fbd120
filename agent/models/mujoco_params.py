"""The changeable physics of a MuJoCo task, without importing ``mujoco``: what the registry needs to list the
``--set`` keys of a MuJoCo spec (:mod:`agent.models.mujoco_task` applies them on an ``MjModel``).

``torso_mass`` is NS-Gym's ``torso_mass`` (the torso body's mass alone, its inertia kept, as NS-Gym's
``MujocoWrapper`` sets it); ``gravity`` the magnitude of the z component (NS-Gym's ``gravity`` vector is
``(0, 0, −gravity)``); ``friction`` a scale on every geom's sliding friction (NS-Gym's ``floor_friction`` alone has
no effect on the Ant below 1: MuJoCo takes the larger of two geoms' frictions, and the legs' is 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.models.base import check_real

#: The Ant XML's torso mass as MuJoCo compiles it (a sphere of radius 0.25 at density 5).
ANT_TORSO_MASS = 0.32724923474893675

_BOUNDS = (("torso_mass", 0.0, 1e3, True), ("gravity", 0.0, 1e3, False), ("friction", 0.0, 100.0, True))


@dataclass(frozen=True)
class MujocoParams:
    """The changeable physics of a MuJoCo task. Validated on construction."""

    torso_mass: float = ANT_TORSO_MASS
    gravity: float = 9.81
    friction: float = 1.0

    def __post_init__(self) -> None:
        for name, lo, hi, lo_open in _BOUNDS:
            object.__setattr__(self, name, check_real(name, getattr(self, name), lo, hi, lo_open=lo_open))

    def to_dict(self) -> dict[str, float]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}  # asdict deep-copies: slower

    def as_array(self) -> np.ndarray:
        """torso_mass, gravity, friction."""
        return np.array([self.torso_mass, self.gravity, self.friction])
