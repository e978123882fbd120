"""The stale Q that PA-MCTS mixes in: learned before the change, on the problem's stationary params.

Sources: ``dqn`` (a Double-DQN checkpoint: the shipped one of the environment, or a given file) and
``stale-vi`` (tabular models: exact value iteration on the stationary model, the best stale Q there
can be). A shipped checkpoint that does not fit the problem (another map) gives way to ``stale-vi``
on a tabular model, said in one log line; a checkpoint the user gave must fit, or it is refused with
a :class:`~agent.policies.checkpoints.CheckpointError` naming both shapes.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from agent.models.base import ParamError

SOURCES = ("dqn", "stale-vi")

log = logging.getLogger("pamcts.stale")


def stale_q(env: str, source: str = "dqn", checkpoint: str | Path | None = None, params: Any = None) -> Any:
    """The Q source of ``env`` for a problem played at ``params`` (default: the stationary one); for an environment
    with a box action, its stale policy (:class:`agent.policies.sb3.SACPolicy`, its critic the Q)."""
    from agent.envs import get

    spec = get(env)
    if source not in SOURCES:
        raise ParamError("q", f"{source!r}; accepted: {', '.join(SOURCES)}")
    if spec.box is not None:  # a box action's stale policy: a SAC's actor and critic
        from agent.policies.sb3 import stale_policy

        if source != "dqn":
            raise ParamError("q", f"{env} has a box action: its stale policy is a checkpoint (--q dqn, the default)")
        return stale_policy(str(checkpoint) if checkpoint is not None else spec.box.policy)
    base = spec.stationary_params(params)
    model = spec.make_model(base)
    if source == "stale-vi":
        return _value_iteration(env, model)
    if checkpoint is None and spec.stale_q.checkpoint is None:
        if spec.tabular:
            log.info("%s: no shipped DQN checkpoint; the stale Q is value iteration on the stationary model", env)
            return _value_iteration(env, model)
        raise ParamError("checkpoint", f"{env} ships no stale-Q checkpoint; give one (pamcts train makes it)")
    return _checkpoint_q(env, model, checkpoint, spec.stale_q.checkpoint)


def _value_iteration(env: str, model: Any) -> Any:
    from agent.policies.optimal import TabularQ

    if getattr(model, "tables", None) is None:
        raise ParamError("q", f"stale-vi needs a tabular environment; {env} has no transition tables")
    return TabularQ(model)


def shipped_checkpoint(name: str | Path) -> Path:
    """A spec's checkpoint: a path, or the name of one shipped in ``agent/checkpoints/`` (``dqn_<name>.pt``)."""
    from agent.policies.checkpoints import CHECKPOINT_DIR

    text = str(name)
    if "/" in text or text.endswith((".pt", ".json")):
        return Path(text)
    return CHECKPOINT_DIR / f"dqn_{text}.pt"


def _checkpoint_q(env: str, model: Any, checkpoint: str | Path | None, shipped: str | Path | None) -> Any:
    from agent.policies.checkpoints import CheckpointError, checkpoint_paths
    from agent.policies.dqn import load_stale_q

    path = checkpoint if checkpoint is not None else shipped_checkpoint(shipped)
    q = load_stale_q(env, path)
    problem = q.misfit(model)
    if problem is None:
        return q
    if checkpoint is None and getattr(model, "tables", None) is not None:
        log.warning("%s: the shipped checkpoint does not fit this problem (%s); the stale Q is value iteration "
                    "on its stationary model (pamcts train --set ... makes a DQN for it)", env, problem)
        return _value_iteration(env, model)
    raise CheckpointError(checkpoint_paths(path)[0], problem)


def optimal_q(env: str, params: Any, max_steps: int | None = None) -> Any:
    """Exact Q of the true params for the undiscounted return of episodes of ``max_steps`` moves (None: the
    model's own limit): the optimum evaluate reports."""
    from agent.envs import get
    from agent.policies.optimal import TabularQ

    return TabularQ(get(env).make_model(params, max_steps), gamma=1.0)


def stale_rollout_policy(env: str, source: str = "dqn", checkpoint: str | None = None, epsilon: float = 0.2,
                         params: Any = None) -> np.ndarray:
    """``policy[cell, action]``: ε-greedy on the stale Q (what the rollouts of ``--rollout stale-q`` follow)."""
    from agent.envs import get
    from agent.models.tabular import TabularState

    spec = get(env)
    q = stale_q(env, source, checkpoint, params)
    model = spec.make_model(spec.stationary_params(params))
    n_a = model.n_actions
    policy = np.full((model.tables.n_cells, n_a), epsilon / n_a)
    for cell in range(model.tables.n_cells):
        policy[cell, int(np.argmax(q(TabularState(cell, 0))))] += 1.0 - epsilon
    return policy


__all__ = ["SOURCES", "optimal_q", "shipped_checkpoint", "stale_q", "stale_rollout_policy"]
