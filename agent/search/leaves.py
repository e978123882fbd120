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


__all__ = ["determinization_bound", "discounted_values"]
