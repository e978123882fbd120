"""Finite-horizon value iteration on the tabular models: the exact optimum and a Q source.

Episodes have a step limit (FrozenLake 200, Cliff 100) and the cliff pays by move count, so the
optimal values depend on the step t: ``Q[t, cell, action]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numba import njit

from agent.models.base import GAMMA
from agent.models.tabular import Tables, TabularModel, TabularState


def q_values(tables: Tables, max_steps: int, gamma: float = GAMMA) -> np.ndarray:
    """``Q[t, s, a]`` for t in 0..max_steps-1 (``Q[max_steps] = 0``): optimal discounted returns."""
    n_s, n_a, _ = tables.probs.shape
    q = np.zeros((max_steps + 1, n_s, n_a))
    v_next = np.zeros(n_s)
    cont = ~tables.done
    for t in range(max_steps - 1, -1, -1):
        r = tables.rbase + tables.rstep * (t + 1)
        q[t] = np.sum(tables.probs * (r + gamma * cont * v_next[tables.nxt]), axis=2)
        v_next = q[t].max(axis=1)
    return q


def schedule_q(steps: Sequence[Tables], gamma: float = 1.0,
               policy: Sequence[np.ndarray] | None = None) -> list[np.ndarray]:
    """``Q[t][cell, action]`` of the finite-horizon problem whose move t follows ``steps[t]`` (a drift's schedule;
    worth 0 after the last), by backward induction on the ``gamma``-discounted (default: undiscounted) return: the
    optimal values, or with ``policy`` (``policy[t][cell]``) those of following it."""
    out: list[np.ndarray] = []
    v = np.zeros(steps[0].n_cells)
    for t in range(len(steps) - 1, -1, -1):
        tb = steps[t]
        q = (tb.probs * (tb.rbase + tb.rstep * (t + 1) + gamma * np.where(tb.done, 0.0, v[tb.nxt]))).sum(axis=-1)
        out.append(q)
        v = q.max(axis=1) if policy is None else q[np.arange(q.shape[0]), policy[t]]
    return out[::-1]


@njit(cache=True)
def policy_backup(probs, nxt, rbase, rstep, done, acts, t, v_next, out):
    """One step of exact policy evaluation, for several policies at once: ``out[i, cell]`` is the expected
    undiscounted return from ``cell`` at step ``t`` of policy i, which takes ``acts[i, cell]`` there and is
    worth ``v_next[i, ·]`` at step t + 1."""
    for i in range(acts.shape[0]):
        for cell in range(probs.shape[0]):
            a = acts[i, cell]
            total = 0.0
            for k in range(probs.shape[2]):
                p = probs[cell, a, k]
                if p == 0.0:
                    continue
                later = 0.0 if done[cell, a, k] else v_next[i, nxt[cell, a, k]]
                total += p * (rbase[cell, a, k] + rstep[cell, a, k] * (t + 1) + later)
            out[i, cell] = total


class TabularQ:
    """A Q source (``q(state) -> Q[a]``) backed by a value-iteration table."""

    def __init__(self, model: TabularModel, gamma: float = GAMMA) -> None:
        self.model = model
        self.table = q_values(model.tables, model.max_steps, gamma)

    def __call__(self, state: TabularState) -> np.ndarray:
        return self.table[min(state.moves, self.model.max_steps), state.cell]

    def at_step(self, t: int) -> np.ndarray:
        """``Q[cell, action]`` of every cell at step ``t`` (what calling it on each cell's state returns)."""
        return self.table[min(t, self.model.max_steps)]

    def value(self, state: TabularState) -> float:
        return float(self(state).max())
