"""The pieces the model shares with the world (:mod:`agent.worlds.lunarlander`): reading the bodies,
canonicalising the centre of mass, the emulated sleep timers, the terrain and the observation."""

from __future__ import annotations

from typing import Any

import numpy as np

from agent.models.lunarlander.box2d_memory import (
    BodyView,
    FixtureIndex,
    JointView,
    check_layout,
    read_contact_order,
    read_contacts,
)
from agent.models.lunarlander.params import (
    _ANG_TOL_SQR,
    _DT,
    _F32,
    _LIN_TOL_SQR,
    _TIME_TO_SLEEP,
    FPS,
    HELIPAD_Y,
    LEG_DOWN,
    SCALE,
    VIEWPORT_H,
    VIEWPORT_W,
    LunarLanderState,
)

# ---------------------------------------------------------------------------------------------
# Pieces shared with the world (agent.worlds.lunarlander)


def read_bodies(views: tuple[BodyView, ...]) -> tuple[tuple[float, float, float, float, float, float], ...]:
    """Position, angle and velocities of each body, as Python floats (float32 values)."""
    return tuple(v.read() for v in views)


def canonicalize(lander: Any) -> None:
    """Re-set the lander's transform so its centre of mass is what a restore will compute.

    Box2D integrates the centre of mass ``c`` and derives the origin ``p = c - R(angle) * lc``
    (float32). A restore can only call ``SetTransform(p, angle)``, which recomputes
    ``c = R(angle) * lc + p``; when the float32 rounding hits a tie (about 1% of steps) that
    is one ulp off the integrated ``c`` and some ``c`` are unreachable from any ``p``. The world
    calls this after every step, which moves ``c`` to the restorable value (an ulp at most), so
    its snapshots restore bit-exactly. (The model needs no such call: its snapshots keep ``p``,
    and every restore derives ``c`` from it.)
    """
    lander.transform = (lander.position, lander.angle)


def update_sleep(
    sleep_time: tuple[float, float, float], bodies: tuple[tuple[float, ...], ...]
) -> tuple[tuple[float, float, float], bool]:
    """Box2D's island sleep timers after a step: ``(new timers, island falls asleep)``.

    Mirrors ``b2Island::Solve``: a body moving faster than the tolerances resets its timer, a
    slower one adds ``dt`` (float32); the island sleeps when the smallest timer reaches 0.5 s.
    """
    out = []
    for st, (_, _, _, vx, vy, w) in zip(sleep_time, bodies, strict=True):
        if abs(w) > 0.05 or abs(vx) > 0.02 or abs(vy) > 0.02:  # clearly above the tolerances
            out.append(0.0)
            continue
        fw, fx, fy = _F32(w), _F32(vx), _F32(vy)
        if fw * fw > _ANG_TOL_SQR or fx * fx + fy * fy > _LIN_TOL_SQR:
            out.append(0.0)
        else:
            out.append(float(_F32(st) + _DT))
    return (out[0], out[1], out[2]), min(out) >= _TIME_TO_SLEEP


def terrain_of(env: Any) -> tuple[float, ...]:
    """The smoothed terrain heights a gymnasium LunarLander drew at its last reset."""
    polys = env.sky_polys
    return tuple(float(p[0][1]) for p in polys) + (float(polys[-1][1][1]),)


def observation(state: LunarLanderState) -> np.ndarray:
    """The 8-dim float32 observation gymnasium returns for ``state`` (same expressions)."""
    return np.array(_obs_list(state.bodies[0], state.ground_contact), dtype=np.float32)


def _obs_list(lander: tuple[float, ...], contact: tuple[bool, bool]) -> list[float]:
    x, y, angle, vx, vy, w = lander
    return [
        (x - VIEWPORT_W / SCALE / 2) / (VIEWPORT_W / SCALE / 2),
        (y - (HELIPAD_Y + LEG_DOWN / SCALE)) / (VIEWPORT_H / SCALE / 2),
        vx * (VIEWPORT_W / SCALE / 2) / FPS,
        vy * (VIEWPORT_H / SCALE / 2) / FPS,
        angle,
        20.0 * w / FPS,
        1.0 if contact[0] else 0.0,
        1.0 if contact[1] else 0.0,
    ]


class EnvReader:
    """Snapshots a (stock) gymnasium LunarLander env; rebuilt after every reset."""

    def __init__(self, env: Any) -> None:
        check_layout()
        self.env = env
        self.bodies = (env.lander, env.legs[0], env.legs[1])
        self.views = tuple(BodyView(b) for b in self.bodies)
        self.joints = (JointView(env.legs[0].joint), JointView(env.legs[1].joint))
        self.index = FixtureIndex(self.bodies, env.moon)
        self.contact_manager = env.world.contactManager
        self.terrain = terrain_of(env)

    def state(self, sleep_time: tuple[float, float, float], t: int) -> LunarLanderState:
        env = self.env
        bodies = self.bodies
        awake = (bool(bodies[0].awake), bool(bodies[1].awake), bool(bodies[2].awake))
        return LunarLanderState(
            bodies=read_bodies(self.views),
            joints=(self.joints[0].read(), self.joints[1].read()),
            contacts=read_contacts(env.world, self.contact_manager, self.index),
            contact_order=read_contact_order(env.world, self.contact_manager, self.index),
            awake=awake,
            sleep_time=sleep_time if all(awake) else (0.0, 0.0, 0.0),
            ground_contact=(bool(env.legs[0].ground_contact), bool(env.legs[1].ground_contact)),
            game_over=bool(env.game_over),
            prev_shaping=None if env.prev_shaping is None else float(env.prev_shaping),
            wind_idx=int(env.wind_idx),
            torque_idx=int(env.torque_idx),
            t=int(t),
            terrain=self.terrain,
        )


__all__ = ["EnvReader", "canonicalize", "observation", "read_bodies", "terrain_of", "update_sleep"]
