"""A ReLU MLP evaluated in compiled code: the stale Q inside the compiled search, and its numpy inference."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def mlp_single(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """One input through the ReLU MLP packed by :func:`pack_weights` (compiled; no BLAS, no threads).

    numpy's ``W @ x`` on a 64x64 layer goes through OpenBLAS, which may wake its thread pool for a
    single matrix-vector product; on a busy machine that costs tens of µs. Here the inner loop runs
    over the outputs (independent sums, so it vectorises) and each output still adds its inputs in
    order 0..n_in-1.
    """
    n_layers = sizes.size - 1
    width = sizes.max()
    cur = np.empty(width)
    nxt = np.empty(width)
    cur[: sizes[0]] = x
    off = 0
    for layer in range(n_layers):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        bias = off + n_in * n_out
        for j in range(n_out):
            nxt[j] = flat[bias + j]
        for i in range(n_in):
            xi = cur[i]
            row = off + i * n_out
            for j in range(n_out):
                nxt[j] += flat[row + j] * xi
        if layer < n_layers - 1:
            for j in range(n_out):
                if nxt[j] < 0.0:
                    nxt[j] = 0.0
        off = bias + n_out
        cur, nxt = nxt, cur
    return cur[: sizes[n_layers]].copy()


@njit(cache=True)
def best_value(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> float:  # pragma: no cover (compiled)
    """``max_a Q(x, a)`` of the MLP."""
    q = mlp_single(x, flat, sizes)
    return q.max()


@njit(cache=True)
def greedy_action(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> int:  # pragma: no cover (compiled)
    """``argmax_a Q(x, a)`` of the MLP (the first of equal maxima)."""
    return int(np.argmax(mlp_single(x, flat, sizes)))
