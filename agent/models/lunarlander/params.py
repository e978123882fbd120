"""LunarLander's constants (gymnasium 1.4.0's ``lunar_lander.py``), its params and its snapshot state."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, NamedTuple

import numpy as np

from agent.models.base import ParamError, check_real

# Constants of gymnasium's lunar_lander.py (gymnasium 1.4.0).
FPS = 50


SCALE = 30.0


MAIN_ENGINE_POWER = 13.0


SIDE_ENGINE_POWER = 0.6


LEG_DOWN = 18


SIDE_ENGINE_HEIGHT = 14


SIDE_ENGINE_AWAY = 12


MAIN_ENGINE_Y_LOCATION = 4


VIEWPORT_W = 600


VIEWPORT_H = 400


W = VIEWPORT_W / SCALE


H = VIEWPORT_H / SCALE


HELIPAD_Y = H / 4


CHUNKS = 11


#: Episode length of ``LunarLander-v3`` (its registered ``max_episode_steps``).
MAX_STEPS = 1000


N_ACTIONS = 4


_ACTIONS = (0, 1, 2, 3)


# Box2D's sleep constants, as float32 (b2Settings.h, b2Island.cpp).
_F32 = np.float32


_DT = _F32(1.0 / FPS)


_LIN_TOL_SQR = _F32(0.01) * _F32(0.01)


_ANG_TOL_SQR = _F32(2.0 / 180.0 * math.pi) * _F32(2.0 / 180.0 * math.pi)


_TIME_TO_SLEEP = _F32(0.5)


# Conservative reach of each body below its origin (m) plus the broad-phase margin: above this
# height over the highest terrain point no proxy of the lander can overlap the moon.
_GROUND_CLEARANCE = 2.0


WIND_POWER_MAX = 50.0


TURBULENCE_POWER_MAX = 5.0


GRAVITY_MIN = -12.0


def _check_open(field: str, value: Any, lo: float, hi: float) -> float:
    """``value`` as a finite float strictly inside (lo, hi), else :class:`ParamError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParamError(field, f"expected a number, got {value!r}") from None
    if not (math.isfinite(v) and lo < v < hi):
        raise ParamError(field, f"{value!r} is outside the accepted range ({lo}, {hi})")
    return v


@dataclass(frozen=True)
class LunarLanderParams:
    """The world's changeable physics.

    ``wind_power`` in [0, 50] N: gymnasium recommends 0..20 (the paper's settings are 0, 10, 15,
    20) and only warns beyond; up to 50 N (about the lander's weight) is accepted for stress tests.
    ``turbulence_power`` in [0, 5] N·m: gymnasium recommends 0..2 and warns beyond.
    ``gravity`` in (-12, 0) m/s²: gymnasium asserts exactly this range.
    """

    wind_power: float = 0.0
    turbulence_power: float = 0.0
    gravity: float = -10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "wind_power", check_real("wind_power", self.wind_power, 0.0, WIND_POWER_MAX))
        object.__setattr__(
            self,
            "turbulence_power",
            check_real("turbulence_power", self.turbulence_power, 0.0, TURBULENCE_POWER_MAX),
        )
        object.__setattr__(self, "gravity", _check_open("gravity", self.gravity, GRAVITY_MIN, 0.0))

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


class LunarLanderState(NamedTuple):
    """An immutable snapshot of an episode (see the module docstring for what is where).

    Bodies are indexed 0 = lander, 1 and 2 = gymnasium's ``legs[0]`` and ``legs[1]`` (observation
    entries 6 and 7); terrain edges by their index in the moon body's fixture list.
    """

    bodies: tuple[tuple[float, float, float, float, float, float], ...]  # (x, y, angle, vx, vy, omega)
    joints: tuple[tuple[float, float, float, float, int], ...]  # per leg: impulse x, y, limit; motor; state
    contacts: tuple[tuple[int, int, tuple[tuple[int, float, float], ...]], ...]  # (body, edge, points)
    contact_order: tuple[tuple[int, int], ...]  # (body, edge) of every contact, newest first
    awake: tuple[bool, bool, bool]
    sleep_time: tuple[float, float, float]  # Box2D's sleep timers (emulated), float32 values
    ground_contact: tuple[bool, bool]
    game_over: bool
    prev_shaping: float | None
    wind_idx: int
    torque_idx: int
    t: int
    terrain: tuple[float, ...]  # the CHUNKS smoothed heights of the moon's surface


__all__ = ["CHUNKS", "FPS", "GRAVITY_MIN", "H", "HELIPAD_Y", "LEG_DOWN", "LunarLanderParams", "LunarLanderState",
           "MAIN_ENGINE_POWER", "MAIN_ENGINE_Y_LOCATION", "MAX_STEPS", "N_ACTIONS", "SCALE",
           "SIDE_ENGINE_AWAY", "SIDE_ENGINE_HEIGHT", "SIDE_ENGINE_POWER", "TURBULENCE_POWER_MAX",
           "VIEWPORT_H", "VIEWPORT_W", "W", "WIND_POWER_MAX"]
