"""The LunarLander world: gymnasium ``LunarLander-v3`` (discrete, ``enable_wind=True``), 1000 steps.

The physics is gymnasium's own env. By default (``replayable=True``) one invisible adjustment makes
every world state exactly restorable into the agent's model
(:class:`agent.models.lunarlander.LunarLanderModel`): after every step the lander's transform is
re-set to itself (:func:`~agent.models.lunarlander.canonicalize`), which moves its float32 centre
of mass by one ulp in the ~1% of steps where Box2D's rounding would make that centre
unreachable by a restore. ``replayable=False`` gives stock gymnasium behaviour.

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
    EnvReader,
    LunarLanderParams,
    LunarLanderState,
    canonicalize,
    read_bodies,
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
        self._reader: EnvReader | None = None
        self.set_params(params)

    @property
    def unwrapped(self) -> Any:
        return self.env.unwrapped

    def reset(self, seed: int) -> np.ndarray:
        self.obs, _ = self.env.reset(seed=int(seed))
        u = self.env.unwrapped
        if self.replayable:
            canonicalize(u.lander)
        u.world.gravity = (0.0, self.params.gravity)
        self.t = 0
        self._reader = EnvReader(u)
        self._sleep, _ = update_sleep((0.0, 0.0, 0.0), read_bodies(self._reader.views))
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

    def _check_reader(self) -> EnvReader:
        # The reader holds raw pointers into this episode's Box2D bodies: refuse to read them if
        # the env was reset behind our back.
        if self._reader is None or self._reader.bodies[0] is not self.env.unwrapped.lander:
            raise RuntimeError("call LunarLanderWorld.reset(seed) first (not env.reset)")
        return self._reader

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool]:
        reader = self._check_reader()
        self.obs, r, term, trunc, _ = self.env.step(int(action))
        if self.replayable:
            canonicalize(self.env.unwrapped.lander)
        self.t += 1
        self._sleep, _ = update_sleep(self._sleep, read_bodies(reader.views))
        return self.obs, float(r), bool(term), bool(trunc)

    def model_state(self) -> LunarLanderState:
        """The snapshot the agent's :class:`~agent.models.lunarlander.LunarLanderModel` plans from."""
        return self._check_reader().state(self._sleep, self.t)
