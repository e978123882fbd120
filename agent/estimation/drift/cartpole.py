"""Drifting CartPole gravity and masspole (:class:`CartPoleDrift`): closed-form per-transition values,
a precision-weighted local-linear regression with forgetting."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from agent.estimation.drift.base import DriftEstimator, line_fit
from agent.models import ParamError
from agent.models.cartpole import CartPoleParams

#: Ranges estimates are clipped into (those of the cartpole spec's ``noise_keys``).
CARTPOLE_RANGES = {"gravity": (1e-3, 1e4), "masspole": (1e-4, 1e4)}


class CartPoleDrift(DriftEstimator):
    """Drifting ``gravity`` and ``masspole`` from closed-form per-transition values.

    Defaults: ``masspole`` a line (``trend``) with ``half_life`` 4 — the values are exact to float
    precision, so the window only has to steady the slope; ``gravity`` a level (no trend) with
    ``half_life`` 0.25, which follows a random walk within a fraction of a step. ``noise_floor``: s.d.
    of the observed state components (default 1e-6, float32 observations included). ``prior``:
    weight of the start params at time -1, as transitions of ``prior_sd`` (relative) s.d.
    """

    env = "cartpole"
    keys = ("gravity", "masspole")
    default_half_life = {"gravity": 0.25, "masspole": 4.0}
    default_trend = {"gravity": False, "masspole": True}

    def __init__(self, params0: CartPoleParams | None = None, *, half_life: Any = None, trend: Any = None,
                 window: int = 64, prior: float = 1.0, prior_sd: float = 0.5, noise_floor: float = 1e-6) -> None:
        if not (isinstance(noise_floor, int | float) and noise_floor > 0):
            raise ParamError("noise_floor", f"{noise_floor!r}: expected a number > 0")
        if not (isinstance(prior_sd, int | float) and prior_sd > 0):
            raise ParamError("prior_sd", f"{prior_sd!r}: expected a number > 0")
        self.noise_floor = float(noise_floor)
        self.prior_sd = float(prior_sd)
        super().__init__(params0 if params0 is not None else CartPoleParams(), half_life=half_life, trend=trend,
                         window=window, prior=prior)

    def per_transition(self, state: Any, action: int, next_state: Any) -> tuple[float, float, float, float] | None:
        """``(gravity, var, masspole, var)`` from one transition; None when it is not one Euler step."""
        p = self.params0
        x, x_dot, th, w = map(float, state)
        x2, x_dot2, th2, w2 = map(float, next_state)
        tol = 10.0 * self.noise_floor * (1.0 + abs(x) + abs(th))
        if abs(x2 - (x + p.tau * x_dot)) > tol or abs(th2 - (th + p.tau * w)) > tol:
            return None
        a, xacc = (w2 - w) / p.tau, (x_dot2 - x_dot) / p.tau
        sd_a = math.sqrt(2.0) * self.noise_floor * (1.0 + abs(w)) / p.tau
        sd_x = math.sqrt(2.0) * self.noise_floor * (1.0 + abs(x_dot)) / p.tau
        sin, cos, length, mc = math.sin(th), math.cos(th), p.length, p.masscart
        force = p.force_mag if action == 1 else -p.force_mag
        g = ((4.0 / 3.0) * length * a + cos * xacc) / sin if sin != 0.0 else 0.0
        var_g = ((4.0 / 3.0 * length * sd_a) ** 2 + (cos * sd_x) ** 2) / sin**2 if sin != 0.0 else math.inf
        den = xacc - length * (w * w * sin - a * cos)
        num = force - mc * xacc
        if den != 0.0:
            m = num / den
            var_m = ((mc * den + num) / den**2 * sd_x) ** 2 + (num * length * cos / den**2 * sd_a) ** 2
        else:
            m, var_m = 0.0, math.inf
        return g, var_g, m, var_m

    def _row(self, state: Any, action: int, next_state: Any) -> tuple | None:
        return self.per_transition(state, action, next_state)

    # The fit is a weighted least squares over the window. While the clock only advances (no explicit
    # ``t``), its weighted sums are kept up to date at each ``observe``: observe, params and trend take
    # ~26 us a step together, where the fit over 64 transitions computed afresh took ~190 us.
    # ``direct_solve`` is that fit, used with explicit steps.

    def reset(self) -> None:
        super().reset()
        # per key: [sum w, sum w d, sum w d^2, sum w y, sum w d y, rows], d = row time - (t - 1)
        self._sums = {k: [0.0, 0.0, 0.0, 0.0, 0.0, 0] for k in self.keys}
        self._sums_t = -1
        self._running = True

    def observe(self, state: Any, action: int, next_state: Any, t: int | None = None) -> None:
        full = len(self._rows) == self._rows.maxlen
        oldest = self._rows[0] if full else None
        used = self.used
        super().observe(state, action, next_state, t)
        if t is not None:  # pooled by episode step: times go back and forth, weights by |T - t|
            self._running = False
        if not self._running:
            return
        now = self.t - 1
        self._shift(now)
        if self.used > used:
            self._add(self._rows[-1], 1.0)
            if oldest is not None:
                self._add(oldest, -1.0)

    def _shift(self, now: int) -> None:
        """Re-reference the running sums from time ``_sums_t`` to ``now`` (weights decay, d moves)."""
        step = now - self._sums_t
        if step:
            for key, s in self._sums.items():
                f = self.decay[key] ** step
                s0, s1, s2, s3, s4 = s[:5]
                s[:5] = [f * s0, f * (s1 - step * s0), f * (s2 - 2 * step * s1 + step * step * s0), f * s3,
                         f * (s4 - step * s3)]
            self._sums_t = now

    def _add(self, row: tuple, sign: float) -> None:
        d = row[0] - self._sums_t
        for j, key in enumerate(self.keys):
            y, var = row[1 + 2 * j], row[2 + 2 * j]
            if not (math.isfinite(var) and math.isfinite(y) and var > 0):
                continue
            w = sign * self.decay[key] ** abs(d) / var
            s = self._sums[key]
            s[0] += w
            s[1] += w * d
            s[2] += w * d * d
            s[3] += w * y
            s[4] += w * d * y
            s[5] += 1 if sign > 0 else -1

    def _solve(self) -> dict[str, tuple[float, float, float]]:
        if not self._running:
            return self.direct_solve()
        out = {}
        for key in self.keys:
            s0, s1, s2, s3, s4, rows = self._sums[key]
            v0 = float(getattr(self.params0, key))
            if rows <= 0:
                out[key] = (v0, 0.0, abs(v0) * self.prior_sd)
                continue
            w0 = self._prior_weight(key) / (self.prior_sd * max(abs(v0), 1e-9)) ** 2
            d0 = -float(self.t)
            out[key] = self._line_sums(s0 + w0, s1 + w0 * d0, s2 + w0 * d0 * d0, s3 + w0 * v0, s4 + w0 * d0 * v0,
                                       v0, self.fit_trend[key])
        return out

    def _line_sums(self, sw: float, swd: float, swdd: float, swy: float, swdy: float, v0: float,
                   trend: bool) -> tuple[float, float, float]:
        """:meth:`_line` from the weighted sums."""
        if not sw > 0:
            return v0, 0.0, abs(v0) * self.prior_sd
        if not trend:
            return swy / sw, 0.0, 1.0 / math.sqrt(sw)
        dm, ym = swd / sw, swy / sw
        sdd = swdd - sw * dm * dm
        flat = not sdd > 1e-12 * sw
        slope = 0.0 if flat else (swdy - sw * dm * ym) / sdd
        return ym - slope * dm, slope, math.sqrt(1.0 / sw + (0.0 if flat else dm * dm / sdd))

    def direct_solve(self) -> dict[str, tuple[float, float, float]]:
        """The fit computed afresh from the window's transitions."""
        out = {}
        rows = np.array(self._rows, dtype=float).reshape(-1, 5)
        times = rows[:, 0]
        d = times - (self.t - 1)
        for j, key in enumerate(self.keys):
            decay = self._weights(times, key)
            v0 = float(getattr(self.params0, key))
            y, var = rows[:, 1 + 2 * j], rows[:, 2 + 2 * j]
            ok = np.isfinite(var) & np.isfinite(y) & (var > 0)
            if not ok.any():
                out[key] = (v0, 0.0, abs(v0) * self.prior_sd)
                continue
            w = np.where(ok, decay / np.where(ok, var, 1.0), 0.0)
            w0 = self._prior_weight(key) / (self.prior_sd * max(abs(v0), 1e-9)) ** 2
            dd = np.concatenate([d[ok], [-float(self.t)]])
            yy = np.concatenate([y[ok], [v0]])
            ww = np.concatenate([w[ok], [w0]])
            out[key] = self._line(dd, yy, ww, v0, self.fit_trend[key])
        return out

    def _line(self, d: np.ndarray, y: np.ndarray, w: np.ndarray, v0: float,
              trend: bool) -> tuple[float, float, float]:
        return line_fit(d, y, w, v0, trend, self.prior_sd)

    def params(self, ahead: float = 0.0) -> CartPoleParams:
        values = self._values(ahead)
        clipped = {k: min(max(v, CARTPOLE_RANGES[k][0]), CARTPOLE_RANGES[k][1]) for k, v in values.items()}
        return replace(self.params0, **clipped)


__all__ = ["CARTPOLE_RANGES", "CartPoleDrift"]
