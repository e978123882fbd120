"""A PA-MCTS planner for any registered environment: the search on the up-to-date model and the stale Q."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from agent.envs import get as get_env
from agent.pamcts import Planner
from agent.search.types import SearchConfig


def make_planner(env: str, params: Any = None, *, alpha: float = 0.5, q: str | None = "dqn",
                 checkpoint: str | None = None, config: SearchConfig | None = None,
                 sets: Mapping[str, str] | None = None) -> Planner:
    """The planner that decides on ``env`` at ``params`` (or ``--set``-style ``sets``).

    ``q``: where the stale Q comes from (``"dqn"``: the shipped or given ``checkpoint``; ``"stale-vi"``:
    value iteration on the stationary tabular model; None: no stale Q, so α must be 0, plain MCTS).
    ``config``: search settings other than the environment's defaults. The search is warmed up.
    """
    from agent.policies.stale import stale_q

    spec = get_env(env)
    if params is None:
        params = spec.make_params(sets)
    search = spec.make_search(params, config)
    search.warm_up()
    q_fn = stale_q(env, q, checkpoint, params) if q is not None else None
    return Planner(search, q_fn, alpha)


__all__ = ["make_planner"]
