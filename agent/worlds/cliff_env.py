"""Gymnasium environments of our own: the paper's stochastic Cliff Walking.

Registered as ``pamcts/StochasticCliffWalking-v0`` (gymnasium's CliffWalking is a different MDP:
it resets to the start with -100 on the cliff and pays -1 per step).
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium import spaces

from agent.models.cliffwalking import CLIFF, GOAL, MAX_STEPS, NCOL, NROW, START, CliffParams, move

ENV_ID = "pamcts/StochasticCliffWalking-v0"


class StochasticCliffWalkingEnv(gym.Env):
    """4x12 cliff; with probability ``p`` an action other than DOWN moves one row down instead."""

    metadata = {"render_modes": []}

    def __init__(self, p: float = 0.0) -> None:
        self.params = CliffParams(p=p)
        self.observation_space = spaces.Discrete(NROW * NCOL)
        self.action_space = spaces.Discrete(4)
        self.s = START
        self.moves = 0

    def set_params(self, params: CliffParams) -> None:
        self.params = params

    def outcomes(self, cell: int, action: int) -> dict[int, float]:
        """The next-cell distribution of (cell, action), from the same logic ``step`` uses."""
        p = 0.0 if action == 2 else self.params.p
        out: dict[int, float] = {}
        for prob, b in ((1.0 - p, action), (p, 2)):
            if prob > 0:
                n = move(cell, b)
                out[n] = out.get(n, 0.0) + prob
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.s = START
        self.moves = 0
        return int(self.s), {}

    def step(self, action: int):
        if not self.action_space.contains(action):
            raise ValueError(f"action: {action!r} is outside the accepted range 0..3")
        slipped = action != 2 and self.np_random.random() < self.params.p
        self.s = move(self.s, 2 if slipped else int(action))
        self.moves += 1
        terminated = self.s == GOAL or self.s in CLIFF
        reward = (101 - self.moves) / 100 if self.s == GOAL else 0.0
        return int(self.s), float(reward), bool(terminated), False, {"slipped": bool(slipped)}


def register() -> None:
    """Register the env with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=StochasticCliffWalkingEnv, max_episode_steps=MAX_STEPS)


register()

__all__ = ["ENV_ID", "StochasticCliffWalkingEnv", "register"]
