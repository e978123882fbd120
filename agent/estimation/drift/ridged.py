"""The numerics of :class:`~agent.estimation.drift.compiled.CompiledDrift` in compiled code: the ridged normal
equations of its Gauss-Newton steps and the weighted line fit of its rows (a module of its own so that numba is
imported only where a drift is estimated)."""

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



@njit(cache=True)
def fit_key(times: np.ndarray, y: np.ndarray, var: np.ndarray, now: float, decay: float, w0: float, v0: float,
            trend: bool, prior_sd: float) -> tuple[float, float, float]:  # pragma: no cover (compiled)
    """:func:`agent.estimation.drift.base.line_fit` of one key's rows (values ``y`` with variances ``var`` at
    ``times``; the weight of a row ``decay^|now - time| / var``, the start value ``v0`` with weight ``w0`` at
    ``-now - 1``), in compiled code: ``(level, slope, s.e. of level)`` at time ``now``."""
    sw = w0
    swd = w0 * (-now - 1.0)
    swy = w0 * v0
    n = times.shape[0]
    w = np.zeros(n)
    for i in range(n):
        if np.isfinite(var[i]) and np.isfinite(y[i]) and var[i] > 0:
            w[i] = decay ** abs(now - times[i]) / var[i]
            sw += w[i]
            swd += w[i] * (times[i] - now)
            swy += w[i] * y[i]
    if not sw > 0:
        return v0, 0.0, abs(v0) * prior_sd
    if not trend:
        return swy / sw, 0.0, 1.0 / np.sqrt(sw)
    dm = swd / sw
    ym = swy / sw
    sdd = w0 * (-now - 1.0 - dm) ** 2
    sdy = w0 * (-now - 1.0 - dm) * (v0 - ym)
    for i in range(n):
        if w[i] > 0:
            sdd += w[i] * (times[i] - now - dm) ** 2
            sdy += w[i] * (times[i] - now - dm) * (y[i] - ym)
    slope = sdy / sdd if sdd > 1e-12 * sw else 0.0
    level = ym - slope * dm
    var_level = 1.0 / sw + (dm * dm / sdd if sdd > 1e-12 * sw else 0.0)
    return level, slope, np.sqrt(var_level)



def warm_up() -> None:
    """Compile (or load from numba's cache) both, before any timed step calls them."""
    solve_ridged(np.eye(1), np.eye(1), 0.0)
    fit_key(np.zeros(1), np.zeros(1), np.ones(1), 0.0, 0.5, 1.0, 1.0, True, 0.5)


__all__ = ["fit_key", "solve_ridged", "warm_up"]
