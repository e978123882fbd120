"""Gymnasium environments of our own: the paper's stochastic Cliff Walking.

Registered as ``pamcts/StochasticCliffWalking-v0`` (gymnasium's CliffWalking is a different MDP:
it resets to the start with -100 on the cliff and pays -1 per step). ``gym.make(ENV_ID, p=..., rows=...,
cols=..., max_episode_steps=...)`` makes any size; the registered time limit is the paper's grid's.
"""

from __future__ import annotations

import gymnasium as gym
from gymnasium import spaces

from agent.models.cliffwalking import COLS, MAX_STEPS, ROWS, CliffParams, move

ENV_ID = "pamcts/StochasticCliffWalking-v0"


class StochasticCliffWalkingEnv(gym.Env):
    """A rows x cols cliff (default 4x12); with probability ``p`` an action other than DOWN moves one row down."""

    metadata = {"render_modes": []}

    def __init__(self, p: float = 0.0, rows: int = ROWS, cols: int = COLS) -> None:
        self.params = CliffParams(p=p, rows=rows, cols=cols)
        self.observation_space = spaces.Discrete(self.params.n_cells)
        self.action_space = spaces.Discrete(4)
        self.s = self.params.start
        self.moves = 0

    def set_params(self, params: CliffParams) -> None:
        """New dynamics from the next step; the grid's size cannot change (it is another env)."""
        if (params.rows, params.cols) != (self.params.rows, self.params.cols):
            raise ValueError(f"params: a {params.rows}x{params.cols} cliff in a {self.params.rows}x"
                             f"{self.params.cols} env (make a new env for a new size)")
        self.params = params

    def outcomes(self, cell: int, action: int) -> dict[int, float]:
        """The next-cell distribution of (cell, action), from the same logic ``step`` uses."""
        p = 0.0 if action == 2 else self.params.p
        out: dict[int, float] = {}
        for prob, b in ((1.0 - p, action), (p, 2)):
            if prob > 0:
                n = move(cell, b, self.params.rows, self.params.cols)
                out[n] = out.get(n, 0.0) + prob
        return out

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.s = self.params.start
        self.moves = 0
        return int(self.s), {}

    def step(self, action: int):
        if not self.action_space.contains(action):
            raise ValueError(f"action: {action!r} is outside the accepted range 0..3")
        params = self.params
        slipped = action != 2 and self.np_random.random() < params.p
        self.s = move(self.s, 2 if slipped else int(action), params.rows, params.cols)
        self.moves += 1
        terminated = params.ends(self.s)
        reward = params.reward(self.s, self.moves)
        return int(self.s), float(reward), bool(terminated), False, {"slipped": bool(slipped)}


def register() -> None:
    """Register the env with gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point=StochasticCliffWalkingEnv, max_episode_steps=MAX_STEPS)


register()

__all__ = ["ENV_ID", "StochasticCliffWalkingEnv", "register"]
