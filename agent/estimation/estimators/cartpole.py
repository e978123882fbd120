"""CartPole's transition estimator (:class:`CartPoleEstimator`): gravity and masspole in closed form from the
Euler step, polished by Gauss-Newton, behind a CUSUM change test."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.estimation.estimators.base import GRAVITY_RANGE, MASSPOLE_RANGE, Estimate, TransitionEstimator
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams


def _cartpole_acc(g: Any, m: Any, mc: float, length: float, force: Any, cos: Any, sin: Any, w: Any) -> tuple:
    """gymnasium's (thetaacc, xacc); works on floats and on numpy arrays."""
    total = m + mc
    pml = m * length
    temp = (force + pml * (w * w) * sin) / total
    thetaacc = (g * sin - cos * temp) / (length * (4.0 / 3.0 - m * (cos * cos) / total))
    xacc = temp - pml * thetaacc * cos / total
    return thetaacc, xacc


@dataclass
class _CartFit:
    gravity: float
    masspole: float
    rss: float
    cov: np.ndarray = field(repr=False)


class CartPoleEstimator(TransitionEstimator):
    """Least-squares gravity and pole mass; CUSUM change test on the residuals of the belief.

    ``noise_floor``: residual s.d. (velocity units) the belief is allowed (default 1e-6: float64
    states give ~1e-15, float32 ones ~1e-7). ``ratio``/``threshold``: the CUSUM's alternative s.d.
    multiple and its alarm level in log-likelihood units (one transition with a residual over
    ~7 floors, or several smaller ones, fire it). ``min_transitions``: post-change transitions the
    fit waits for (3 give 6 equations for 2 unknowns). ``window``: the most recent transitions kept.
    """

    env = "cartpole"

    def __init__(
        self,
        params: CartPoleParams | None = None,
        *,
        noise_floor: float = 1e-6,
        ratio: float = 10.0,
        threshold: float = 20.0,
        min_transitions: int = 3,
        window: int = 64,
    ) -> None:
        super().__init__(params if params is not None else CartPoleParams())
        if not (noise_floor > 0 and ratio > 1 and threshold > 0 and min_transitions >= 1 and window >= min_transitions):
            raise ParamError(
                "estimator", "need noise_floor > 0, ratio > 1, threshold > 0, 1 <= min_transitions <= window"
            )
        self.noise_floor = float(noise_floor)
        self.floor = self.noise_floor  # grows to a fit's residual scale when the fit is imperfect
        self.threshold = float(threshold)
        self.min_transitions = int(min_transitions)
        self._a = 0.5 * (1.0 - 1.0 / ratio**2)
        self._b = 2.0 * math.log(ratio)
        self._buf: deque[tuple[float, ...]] = deque(maxlen=int(window))
        self._cusum = 0.0
        self._run = 0  # transitions since the CUSUM last left zero (the candidate change point)

    def residual(self, state: Any, action: int, next_state: Any, params: CartPoleParams | None = None) -> tuple:
        """(theta_dot residual, x_dot residual) of one transition under ``params`` (default: belief)."""
        p = params if params is not None else self._current
        force = p.force_mag if action == 1 else -p.force_mag
        th = float(state[2])
        tacc, xacc = _cartpole_acc(
            p.gravity, p.masspole, p.masscart, p.length, force, math.cos(th), math.sin(th), float(state[3])
        )
        return (
            float(next_state[3]) - float(state[3]) - p.tau * tacc,
            float(next_state[1]) - float(state[1]) - p.tau * xacc,
        )

    def observe(self, state: Any, action: int, next_state: Any) -> Estimate | None:
        idx = self.t
        self.t += 1
        p = self._current
        x, x_dot, th, th_dot = (float(v) for v in state)
        x2, x_dot2, th2, th_dot2 = (float(v) for v in next_state)
        tol = 10.0 * self.noise_floor
        if abs(x2 - (x + p.tau * x_dot)) > tol or abs(th2 - (th + p.tau * th_dot)) > tol:
            self.skipped += 1  # not one Euler step of this tau from this state (e.g. spliced episodes)
            return None
        r1, r2 = self.residual(state, action, next_state)
        z2 = (r1 * r1 + r2 * r2) / (self.floor * self.floor)
        llr = self._a * z2 - self._b
        self._cusum = max(0.0, self._cusum + llr) if math.isfinite(llr) else math.inf
        self._run = self._run + 1 if self._cusum > 0.0 else 0
        force = p.force_mag if action == 1 else -p.force_mag
        self._buf.append((x_dot, th, th_dot, force, x_dot2 - x_dot, th_dot2 - th_dot, float(idx)))
        if self._cusum <= self.threshold:
            self._suspected = False
            return None
        self._suspected = True
        n = min(self._run, len(self._buf))
        if n < self.min_transitions:
            return None
        rows = list(self._buf)[-n:]
        fit = self._fit(np.array(rows, dtype=np.float64))
        stat = self._cusum
        params = replace(p, gravity=fit.gravity, masspole=fit.masspole)
        sd = np.sqrt(np.maximum(np.diag(fit.cov), 0.0))
        est = Estimate(
            params=params,
            sigma={"gravity": float(sd[0]), "masspole": float(sd[1])},
            n=n,
            statistic=float(stat),
            change_at=int(rows[0][6]),
            t=idx,
        )
        self.floor = max(self.noise_floor, math.sqrt(fit.rss / (2 * n)))
        self._cusum, self._run = 0.0, 0
        self._buf = deque(rows, maxlen=self._buf.maxlen)  # drop what came before the change point
        return self._announce(est)

    def _fit(self, rows: np.ndarray) -> _CartFit:
        p = self._current
        mc, length, tau = p.masscart, p.length, p.tau
        x_dot, th, w, force, dxd, dwd = (rows[:, i] for i in range(6))
        cos, sin = np.cos(th), np.sin(th)
        a_obs, b_obs = dwd / tau, dxd / tau

        def resid(g: float, m: float) -> np.ndarray:
            tacc, xacc = _cartpole_acc(g, m, mc, length, force, cos, sin, w)
            return np.concatenate([dwd - tau * tacc, dxd - tau * xacc])

        # closed form: masspole from the xacc equation with the observed thetaacc, then gravity.
        u = b_obs - length * (w * w * sin - a_obs * cos)
        v = force - b_obs * mc
        m = float(np.dot(u, v) / np.dot(u, u)) if np.dot(u, u) > 0 else p.masspole
        if not (math.isfinite(m) and m > 0):
            m = p.masspole
        m = min(max(m, MASSPOLE_RANGE[0]), MASSPOLE_RANGE[1])
        total = m + mc
        temp = (force + m * length * w * w * sin) / total
        y = a_obs * length * (4.0 / 3.0 - m * cos * cos / total) + cos * temp
        ss = float(np.dot(sin, sin))
        g = float(np.dot(sin, y) / ss) if ss > 0 else p.gravity
        if not math.isfinite(g):
            g = p.gravity
        g = min(max(g, GRAVITY_RANGE[0]), GRAVITY_RANGE[1])
        theta = np.array([g, m])
        r = resid(g, m)
        rss = float(np.dot(r, r))

        def jac(th_: np.ndarray) -> np.ndarray:
            cols = []
            for j in range(2):
                h = 1e-6 * max(1.0, abs(th_[j]))
                lo, hi = th_.copy(), th_.copy()
                lo[j] -= h
                hi[j] += h
                if lo[j] <= 0:
                    lo[j] = th_[j]
                    cols.append((resid(*hi) - resid(*lo)) / h)
                else:
                    cols.append((resid(*hi) - resid(*lo)) / (2 * h))
            return -np.stack(cols, axis=1)  # d(prediction)/d(theta) = -d(resid)/d(theta)

        for _ in range(8):  # Gauss-Newton polish (matters only when the states carry noise)
            if rss == 0.0:
                break
            jm = jac(theta)
            step, *_ = np.linalg.lstsq(jm, r, rcond=None)
            cand = theta + step
            cand[0] = min(max(cand[0], GRAVITY_RANGE[0]), GRAVITY_RANGE[1])
            cand[1] = min(max(cand[1], MASSPOLE_RANGE[0]), MASSPOLE_RANGE[1])
            rc = resid(*cand)
            rss_c = float(np.dot(rc, rc))
            if not (math.isfinite(rss_c) and rss_c < rss):
                break
            done = rss - rss_c <= 1e-12 * rss
            theta, r, rss = cand, rc, rss_c
            if done:
                break
        jm = jac(theta)
        n_eq = r.size
        s2 = max(rss / (n_eq - 2) if n_eq > 2 else 0.0, self.noise_floor**2)
        try:
            cov = s2 * np.linalg.inv(jm.T @ jm)
        except np.linalg.LinAlgError:
            cov = np.full((2, 2), np.nan)
        for j in range(2):  # not identified (e.g. every theta ~ 0): say 100 %, finite so it goes on the wire
            if not (math.isfinite(cov[j, j]) and cov[j, j] >= 0):
                cov[j, :] = cov[:, j] = 0.0
                cov[j, j] = theta[j] ** 2
        return _CartFit(float(theta[0]), float(theta[1]), rss, cov)


__all__ = ["CartPoleEstimator"]
