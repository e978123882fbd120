"""The Bellman search's leaf tables over a model's transition tables: the determinization bound and the
exact discounted values of the same finite-horizon problem, each one backward pass."""

from __future__ import annotations

import numpy as np


def determinization_bound(probs: np.ndarray, nxt: np.ndarray, rbase: np.ndarray, rstep: np.ndarray,
                          done: np.ndarray, max_steps: int, gamma: float) -> np.ndarray:
    """``h[t, cell]`` for t in 0..max_steps (``h[max_steps] = 0``): the value when the agent picks outcomes.

    It is ≥ the optimal γ-discounted value of the stochastic model at every (cell, t).
    """
    n_cells = probs.shape[0]
    h = np.zeros((max_steps + 1, n_cells))
    possible = probs > 0.0
    cont = ~done
    for t in range(max_steps - 1, -1, -1):
        val = rbase + rstep * (t + 1) + gamma * cont * h[t + 1][nxt]
        h[t] = np.where(possible, val, -np.inf).max(axis=(1, 2))
    return h


def discounted_values(probs: np.ndarray, nxt: np.ndarray, rbase: np.ndarray, rstep: np.ndarray,
                      done: np.ndarray, max_steps: int, gamma: float) -> np.ndarray:
    """``d[t, cell]`` for t in 0..max_steps (``d[max_steps] = 0``): the optimal ``gamma``-discounted value of
    the same finite-horizon problem, by one backward pass over the tables (the cost of the bound)."""
    n_cells = probs.shape[0]
    d = np.zeros((max_steps + 1, n_cells))
    cont = ~done
    for t in range(max_steps - 1, -1, -1):
        d[t] = (probs * (rbase + rstep * (t + 1) + gamma * cont * d[t + 1][nxt])).sum(axis=2).max(axis=1)
    return d


def unrolled_discounted_values(probs: np.ndarray, nxt: np.ndarray, rbase: np.ndarray, rstep: np.ndarray,
                               done: np.ndarray, max_steps: int, gamma: float, step_cells: int) -> np.ndarray:
    """:func:`discounted_values` of unrolled tables (:mod:`agent.models.unrolled`: cell ``c`` at step ``t`` is
    ``c + step_cells·t``) where a search reads them: ``d[t, c + step_cells·t]``, the only entries a node at step
    ``t`` can have, by one backward pass over the steps' own tables (the other entries are 0). The same values
    as :func:`discounted_values` there, at ``1 / blocks`` of its cost."""
    n = step_cells
    blocks = probs.shape[0] // n
    d = np.zeros((max_steps + 1, probs.shape[0]))
    nxt_d = np.zeros(n)  # d[t + 1] on block t + 1
    for t in range(min(max_steps, blocks) - 1, -1, -1):
        rows = slice(n * t, n * (t + 1))
        follow = nxt[rows] - n * (t + 1)
        inside = (follow >= 0) & (follow < n)
        v_next = np.where(inside, nxt_d[np.clip(follow, 0, n - 1)], 0.0) if t + 1 < blocks else 0.0
        cont = ~done[rows]
        nxt_d = (probs[rows] * (rbase[rows] + rstep[rows] * (t + 1) + gamma * cont * v_next)).sum(axis=2).max(axis=1)
        d[t, rows] = nxt_d
    return d


__all__ = ["determinization_bound", "discounted_values", "unrolled_discounted_values"]
