"""The stale Q's DQN: greedy episodes of a Q source and their summary."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from agent.policies.dqn.encoding import _spec
from agent.seeding import seed_words

# ---------------------------------------------------------------------------------------------
# Greedy evaluation


def episode_limit(env: str, params: Any = None) -> int:
    """Steps after which an episode is cut off (the worlds' time limits)."""
    return int(_spec(env).make_model(params).max_steps)


def episode_seed(seed: int, *stream: int) -> int:
    return seed_words(seed, *stream)


def greedy_returns(
    env: str, q_fn: Callable[[Any], np.ndarray], episodes: int, seed: int, params: Any = None
) -> np.ndarray:
    """Undiscounted returns of the greedy policy ``argmax q_fn(world.model_state())``.

    Episode i resets the world from ``SeedSequence([seed, i])`` (as ``pamcts evaluate --seed`` does).
    """
    from agent.envs import make_world

    params = params if params is not None else _spec(env).default_params()
    world = make_world(env, params)
    limit = episode_limit(env, params)
    out = np.zeros(episodes)
    for i in range(episodes):
        world.reset(episode_seed(seed, i))
        total = 0.0
        while True:
            _, r, term, trunc = world.step(int(np.argmax(q_fn(world.model_state()))))
            total += r
            if term or trunc or world.t >= limit:
                break
        out[i] = total
    return out


def summarize(returns: np.ndarray) -> dict[str, Any]:
    """``{"mean", "stderr", "episodes", "returns"}`` of an array of returns."""
    r = np.asarray(returns, dtype=np.float64)
    return {
        "mean": float(r.mean()),
        "stderr": float(r.std(ddof=1) / math.sqrt(r.size)) if r.size > 1 and np.ptp(r) > 0 else 0.0,
        "episodes": int(r.size),
        "returns": r.tolist(),
    }
