"""Scoring α exactly (``score="exact"``): PA-MCTS's policy at every cell and step of a seed-free search,
evaluated by backward induction."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from agent.alpha.config import EXACT_TIE, SweepConfig, SweepResult
from agent.pamcts import QFn
from agent.search.types import Budget


def seed_free_from(search: Any, start: tuple[Any, int] | None, budget: Budget) -> bool:
    """Whether ``search`` gives its values for every cell at once (``exact_values``) and is seed-free
    from the sweep's start step on (the later steps are then too)."""
    return hasattr(search, "exact_values") and search.seed_free(0 if start is None else int(start[1]), budget)


def _q_at(q_fn: QFn | None, t: int, n_cells: int, n_actions: int) -> np.ndarray:
    """``[cell, action]``: the stale Q of every cell at step ``t`` (zeros without a Q source)."""
    from agent.models.tabular import TabularState

    if q_fn is None:
        return np.zeros((n_cells, n_actions))
    at = getattr(q_fn, "at_step", None)
    table = at(t) if at is not None else None  # a Q source that has them all at once
    if table is not None:
        return np.asarray(table, dtype=np.float64)
    return np.array([np.asarray(q_fn(TabularState(c, t)), dtype=np.float64) for c in range(n_cells)])


def exact_policy(alphas: np.ndarray, q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``[α, cell]``: the action of PA-MCTS with each α of ``alphas`` at every cell, from the stale ``q`` and
    the search values ``g`` (``[cell, action]``, every action tried): :func:`mixed_actions` for all at once."""
    mixed = alphas[:, None, None] * q[None] + (1.0 - alphas)[:, None, None] * g[None]
    mixed[alphas == 0.0] = g  # 0·q + 1·g is g itself
    mixed[alphas == 1.0] = q
    return mixed.argmax(axis=-1)


def exact_sweep(search: Any, q_fn: QFn | None, config: SweepConfig, start: tuple[Any, int] | None = None,
                cancelled: Callable[[], bool] | None = None) -> SweepResult:
    """``select_alpha(score="tables")`` on a seed-free search: every α scored by the exact expected return
    of its PA-MCTS policy, step by step (see the package docstring)."""
    from agent.policies.optimal import policy_backup

    t0 = time.perf_counter()
    grid, iterations, horizon, ties = list(config.grid), config.iterations, config.horizon, config.ties
    model = search.model
    tb = model.tables
    n_cells, n_a, _ = tb.probs.shape
    cell0, step0 = (tb.start, 0) if start is None else (int(start[0].cell), int(start[1]))
    alphas = np.asarray(grid, dtype=np.float64)
    tables = search.tables  # contiguous copies of the model's tables
    v, out = np.zeros((len(grid), n_cells)), np.zeros((len(grid), n_cells))  # each α's return from each cell
    for t in range(min(model.max_steps, step0 + horizon) - 1, step0 - 1, -1):
        acts = exact_policy(alphas, _q_at(q_fn, t, n_cells, n_a), search.exact_values(t))
        policy_backup(*tables, acts, t, v, out)
        v, out = out, v
    est = v[:, cell0]
    tied = [a for a, e in zip(grid, est.tolist(), strict=True) if e >= est.max() - EXACT_TIE]
    return SweepResult(alpha=min(tied) if ties == "smallest" else max(tied),
                       scores={a: float(e) for a, e in zip(grid, est, strict=True)}, stderr=dict.fromkeys(grid, 0.0),
                       episodes=dict.fromkeys(grid, 0), iterations=iterations, wall_s=time.perf_counter() - t0,
                       rounds=1, cancelled=bool(cancelled is not None and cancelled()), history=[list(grid)],
                       score="exact", cells=n_cells, tied=tied, tie=len(tied) == len(grid) > 1)

