"""A ReLU MLP evaluated in compiled code: the stale Q inside the compiled search, and its numpy inference."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, boundscheck=False)
def mlp_into(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray, cur: np.ndarray,
             nxt: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """One input through the ReLU MLP packed by :func:`pack_weights`, in the scratch arrays ``cur`` and ``nxt``
    (each at least the widest layer); returns a view of the output layer in one of them.

    Compiled, without BLAS or threads: numpy's ``W @ x`` on a 64x64 layer goes through OpenBLAS, which may
    wake its thread pool for a single matrix-vector product; on a busy machine that costs tens of µs. Each
    layer adds its inputs' rows in order 0..n_in-1 into the outputs (independent sums over contiguous
    slices, so the inner loop vectorises); an input that is exactly 0 (a ReLU's) adds nothing and is skipped.
    """
    n_layers = sizes.size - 1
    for i in range(sizes[0]):
        cur[i] = x[i]
    off = 0
    for layer in range(n_layers):
        n_in, n_out = sizes[layer], sizes[layer + 1]
        bias = off + n_in * n_out
        b = flat[bias:bias + n_out]
        out = nxt[:n_out]
        for j in range(n_out):
            out[j] = b[j]
        for i in range(n_in):
            xi = cur[i]
            if xi == 0.0:
                continue
            w = flat[off + i * n_out:off + (i + 1) * n_out]
            for j in range(n_out):
                out[j] += w[j] * xi
        if layer < n_layers - 1:
            for j in range(n_out):
                if out[j] < 0.0:
                    out[j] = 0.0
        off = bias + n_out
        cur, nxt = nxt, cur
    return cur[:sizes[n_layers]]


@njit(cache=True)
def mlp_single(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """One input through the ReLU MLP packed by :func:`pack_weights` (:func:`mlp_into` in fresh scratch)."""
    width = sizes.max()
    return mlp_into(x, flat, sizes, np.empty(width), np.empty(width)).copy()


@njit(cache=True)
def best_value(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> float:  # pragma: no cover (compiled)
    """``max_a Q(x, a)`` of the MLP."""
    width = sizes.max()
    return mlp_into(x, flat, sizes, np.empty(width), np.empty(width)).max()


@njit(cache=True)
def greedy_action(x: np.ndarray, flat: np.ndarray, sizes: np.ndarray) -> int:  # pragma: no cover (compiled)
    """``argmax_a Q(x, a)`` of the MLP (the first of equal maxima)."""
    width = sizes.max()
    return int(np.argmax(mlp_into(x, flat, sizes, np.empty(width), np.empty(width))))
