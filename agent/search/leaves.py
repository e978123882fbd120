"""The Bellman search's leaf tables over a model's transition tables: the determinization bound and the
exact discounted values of the same finite-horizon problem, each one backward pass."""

from __future__ import annotations

import numpy as np
from numba import njit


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
    d = np.zeros((max_steps + 1, probs.shape[0]))
    _unrolled_pass(probs, nxt, rbase, rstep, done, int(max_steps), float(gamma), int(step_cells), d)
    return d


@njit(cache=True, inline="always")
def backup(probs, nxt, rbase, rstep, done, cell, a, t, horizon, gamma, v_next):  # pragma: no cover (compiled)
    """``Σ_k p_k (r_k + γ·v_next[s'_k])`` of (cell, t, a), ``v_next`` the values of step t + 1 (0 past ``horizon``
    and at terminal outcomes)."""
    total = 0.0
    for k in range(probs.shape[2]):
        p = probs[cell, a, k]
        if p == 0.0:
            continue
        v = 0.0
        if not done[cell, a, k] and t + 1 < horizon:
            v = v_next[nxt[cell, a, k]]
        total += p * (rbase[cell, a, k] + rstep[cell, a, k] * (t + 1) + gamma * v)
    return total


@njit(cache=True)
def _unrolled_pass(probs, nxt, rbase, rstep, done, max_steps, gamma, n, d):  # pragma: no cover (compiled)
    blocks = probs.shape[0] // n
    for t in range(min(max_steps, blocks) - 1, -1, -1):
        for c in range(n):
            cell = n * t + c
            best = -np.inf
            for a in range(probs.shape[1]):
                best = max(best, backup(probs, nxt, rbase, rstep, done, cell, a, t, max_steps, gamma, d[t + 1]))
            d[t, cell] = best


__all__ = ["backup", "determinization_bound", "discounted_values", "unrolled_discounted_values"]
