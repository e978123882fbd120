"""The ridged normal equations of :class:`~agent.estimation.drift.compiled.CompiledDrift`'s Gauss-Newton steps,
solved in compiled code (a module of its own so that numba is imported only where a drift is estimated)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def solve_ridged(normal: np.ndarray, rhs: np.ndarray, ridge: float) -> np.ndarray:  # pragma: no cover (compiled)
    """``(normal + ridge · trace(normal) · I)⁻¹ rhs`` for the columns of ``rhs`` (Gaussian elimination with
    partial pivoting: the systems have one row per drifting key)."""
    k = normal.shape[0]
    a = normal.copy()
    x = rhs.copy()
    shift = ridge * max(np.trace(normal), 1e-300)
    for i in range(k):
        a[i, i] += shift
    for col in range(k):
        piv = col + np.argmax(np.abs(a[col:, col]))
        if piv != col:
            for j in range(k):
                a[col, j], a[piv, j] = a[piv, j], a[col, j]
            for j in range(x.shape[1]):
                x[col, j], x[piv, j] = x[piv, j], x[col, j]
        for row in range(col + 1, k):
            f = a[row, col] / a[col, col]
            for j in range(col, k):
                a[row, j] -= f * a[col, j]
            for j in range(x.shape[1]):
                x[row, j] -= f * x[col, j]
    for col in range(k - 1, -1, -1):
        for j in range(x.shape[1]):
            acc = x[col, j]
            for m in range(col + 1, k):
                acc -= a[col, m] * x[m, j]
            x[col, j] = acc / a[col, col]
    return x


__all__ = ["solve_ridged"]
