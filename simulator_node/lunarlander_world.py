"""The LunarLander world: gymnasium ``LunarLander-v3`` (discrete, ``enable_wind=True``), 1000 steps.

The physics is gymnasium's own env. By default (``replayable=True``) two invisible adjustments make
every world state exactly restorable into the agent's model
(:class:`agent.models.lunarlander.LunarLanderModel`):

* Box2D warm starting is off (``world.warmStarting = False`` after every reset). Warm starting
  carries last step's joint and contact impulses, which no snapshot can restore; with it on,
  in-flight replays drift by ~1e-3 in the observation over 60 steps.
* After every step the lander's transform is re-set to itself
  (:func:`~agent.models.lunarlander.canonicalize`), which moves its float32 centre of mass by one
  ulp in the ~1/64 of steps where Box2D's rounding would make it unreachable by a restore.

``replayable=False`` gives stock gymnasium behaviour (the model's replays are then approximate).

Besides the common world interface (``reset``, ``set_params``, ``step``, ``model_state``, ``t``,
``params``), :meth:`LunarLanderWorld.set_noise_rng` replaces the env's noise stream (engine
dispersion) until the next reset; the equivalence tests use it to feed world and model the same
draws.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agent.models.lunarlander import (
    MAX_STEPS,
    LunarLanderParams,
    LunarLanderState,
    canonicalize,
    read_bodies,
    terrain_of,
    update_sleep,
)


class LunarLanderWorld:
    """A real gymnasium LunarLander whose wind, turbulence and gravity can change between steps."""

    env_name = "lunarlander"

    def __init__(self, params: LunarLanderParams | None = None, *, replayable: bool = True) -> None:
        params = params if params is not None else LunarLanderParams()
        self.replayable = bool(replayable)
        self.env = gym.make(
            "LunarLander-v3",
            continuous=False,
            enable_wind=True,
            wind_power=params.wind_power,
            turbulence_power=params.turbulence_power,
            gravity=params.gravity,
            max_episode_steps=MAX_STEPS,
        )
        self.params = params
        self.t = 0
        self.obs: np.ndarray | None = None
        self._sleep = (0.0, 0.0, 0.0)
        self._terrain: tuple[float, ...] = ()
        self.set_params(params)

    @property
    def unwrapped(self) -> Any:
        return self.env.unwrapped

    def _bodies(self) -> tuple[Any, ...]:
        u = self.env.unwrapped
        return (u.lander, u.legs[0], u.legs[1])

    def reset(self, seed: int) -> np.ndarray:
        self.obs, _ = self.env.reset(seed=int(seed))
        u = self.env.unwrapped
        if self.replayable:
            u.world.warmStarting = False
            canonicalize(u.lander)
        u.world.gravity = (0.0, self.params.gravity)
        self.t = 0
        self._terrain = terrain_of(u)
        self._sleep, _ = update_sleep((0.0, 0.0, 0.0), read_bodies(self._bodies()))
        return self.obs

    def set_params(self, params: LunarLanderParams) -> None:
        """Takes effect at the next step (wind and turbulence are read every step)."""
        u = self.env.unwrapped
        u.wind_power = params.wind_power
        u.turbulence_power = params.turbulence_power
        u.gravity = params.gravity  # used by the next reset
        u.world.gravity = (0.0, params.gravity)  # the live world
        self.params = params

    def set_noise_rng(self, rng: np.random.Generator) -> None:
        """Draw the engine dispersion from ``rng`` from now until the next reset."""
        self.env.unwrapped.np_random = rng

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        self.obs, r, term, trunc, _ = self.env.step(int(action))
        if self.replayable:
            canonicalize(self.env.unwrapped.lander)
        self.t += 1
        self._sleep, _ = update_sleep(self._sleep, read_bodies(self._bodies()))
        return self.obs, float(r), bool(term), bool(trunc)

    def model_state(self) -> LunarLanderState:
        """The snapshot the agent's :class:`~agent.models.lunarlander.LunarLanderModel` plans from."""
        u = self.env.unwrapped
        bodies = self._bodies()
        return LunarLanderState(
            bodies=read_bodies(bodies),
            awake=tuple(bool(b.awake) for b in bodies),
            sleep_time=self._sleep if all(b.awake for b in bodies) else (0.0, 0.0, 0.0),
            ground_contact=(bool(u.legs[0].ground_contact), bool(u.legs[1].ground_contact)),
            game_over=bool(u.game_over),
            prev_shaping=None if u.prev_shaping is None else float(u.prev_shaping),
            wind_idx=int(u.wind_idx),
            torque_idx=int(u.torque_idx),
            t=self.t,
            terrain=self._terrain,
        )
