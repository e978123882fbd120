"""The drift estimators' base (:class:`DriftEstimator`): a local-linear fit with exponential forgetting,
its clock, its options checked per key."""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

from agent.models import ParamError


def _per_key(name: str, value: Any, keys: tuple[str, ...], check: Any, want: str) -> dict[str, Any]:
    """``value`` for every key, or a mapping from some keys (the others keep their defaults, the first entry)."""
    if isinstance(value, dict):
        unknown = set(value) - set(keys)
        if unknown:
            raise ParamError(name, f"unknown key {sorted(unknown)[0]!r}; accepted: {', '.join(keys)}")
        out = dict(value)
    else:
        out = {k: value for k in keys}
    for k, v in out.items():
        if not check(v):
            raise ParamError(name, f"{v!r} for {k}: expected {want}")
    return out


def _positive(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0


class DriftEstimator:
    """Common interface: ``observe`` transitions, read ``params()``, ``trend()`` and ``sigma()``.

    ``half_life`` and ``trend`` are one value for every drifting key or a mapping per key (a key left
    out keeps the estimator's default); ``trend=False`` fits a level only (slope 0).
    """

    env = ""
    keys: tuple[str, ...] = ()
    #: Defaults per key, set by each estimator.
    default_half_life: dict[str, float] = {}
    default_trend: dict[str, bool] = {}

    def __init__(self, params0: Any, *, half_life: Any, trend: Any, window: int, prior: float) -> None:
        hl = _per_key("half_life", half_life, self.keys, _positive, "a number of steps > 0") \
            if half_life is not None else {}
        tr = _per_key("trend", trend, self.keys, lambda v: isinstance(v, bool), "true or false") if trend is not None \
            else {}
        if not (isinstance(window, int) and not isinstance(window, bool) and window >= 2):
            raise ParamError("window", f"{window!r}: expected an integer >= 2")
        if not (isinstance(prior, int | float) and math.isfinite(prior) and prior >= 0):
            raise ParamError("prior", f"{prior!r}: expected a number >= 0")
        self.params0 = params0
        self.half_life = {k: float(hl.get(k, self.default_half_life[k])) for k in self.keys}
        self.fit_trend = {k: bool(tr.get(k, self.default_trend[k])) for k in self.keys}
        self.window = int(window)
        self.prior = float(prior)
        self.decay = {k: 0.5 ** (1.0 / h) for k, h in self.half_life.items()}
        self.reset()

    def reset(self) -> None:
        """Forget every transition: the estimate is the start params again (a new NS-Gym episode)."""
        self.t = 0  # observe calls since the start or the last reset
        self.used = 0  # transitions that entered the fit
        self.skipped = 0  # transitions that carried no information (or contradicted the model)
        self._rows: deque[tuple] = deque(maxlen=self.window)
        self._fit: dict[str, tuple[float, float, float]] | None = None  # key -> (level, slope, s.e. of level)

    def reset_episode(self) -> None:
        """An episode ended; the same as :meth:`reset` (NS-Gym restores the start params at reset)."""
        self.reset()

    def observe(self, state: Any, action: int, next_state: Any, t: int | None = None) -> None:
        """One transition of the planning model's states; advances the clock by one step.

        ``t``: the transition's step in its episode (NS-Gym's ``env.t`` before the step), for a schedule
        that restarts with every episode: then keep the estimator across episodes (no :meth:`reset`) and
        the transitions of earlier episodes at nearby steps count too (weights fall with ``|T - t|``).
        Default: the number of ``observe`` calls since the last reset.
        """
        idx = self.t if t is None else int(t)
        if idx < 0:
            raise ParamError("t", f"{t!r}: expected a step index >= 0")
        self.t = idx + 1
        self._fit = None
        row = self._row(state, int(action), next_state)
        if row is None:
            self.skipped += 1
            return
        self.used += 1
        self._rows.append((float(idx), *row))

    def _row(self, state: Any, action: int, next_state: Any) -> tuple | None:
        raise NotImplementedError

    def _weights(self, times: np.ndarray, key: str) -> np.ndarray:
        return self.decay[key] ** np.abs(self.t - 1 - times)

    def _prior_weight(self, key: str) -> float:
        """The start params' weight now: ``prior`` at time -1, forgotten like data."""
        return self.prior * self.decay[key] ** self.t

    def _fitted(self) -> dict[str, tuple[float, float, float]]:
        if self._fit is None:
            self._fit = self._solve()
        return self._fit

    def _solve(self) -> dict[str, tuple[float, float, float]]:
        raise NotImplementedError

    def _values(self, ahead: float) -> dict[str, float]:
        fit = self._fitted()
        return {k: level + ahead * slope for k, (level, slope, _) in fit.items()}

    def params(self, ahead: float = 0.0) -> Any:
        """The estimated params of the last observed transition; ``ahead=k``: extrapolated ``k`` steps on."""
        raise NotImplementedError

    def trend(self) -> dict[str, float]:
        """Estimated change per step of each drifting key."""
        return {k: slope for k, (_, slope, _) in self._fitted().items()}

    def sigma(self) -> dict[str, float]:
        """Standard error of each drifting key's current estimate (from the fit's curvature)."""
        return {k: se for k, (_, _, se) in self._fitted().items()}


def line_fit(d: np.ndarray, y: np.ndarray, w: np.ndarray, v0: float, trend: bool,
             prior_sd: float) -> tuple[float, float, float]:
    """Weighted least squares of ``y = level + slope d`` (slope 0 without ``trend``): (level, slope, s.e. of
    level in units of the per-transition s.d.); with no weight, ``v0`` and ``prior_sd`` of it."""
    sw = float(w.sum())
    if not sw > 0:
        return v0, 0.0, abs(v0) * prior_sd
    if not trend:
        return float(w @ y) / sw, 0.0, 1.0 / math.sqrt(sw)
    dm = float(w @ d) / sw
    ym = float(w @ y) / sw
    sdd = float(w @ ((d - dm) ** 2))
    slope = float(w @ ((d - dm) * (y - ym))) / sdd if sdd > 1e-12 * sw else 0.0
    level = ym - slope * dm
    var_level = 1.0 / sw + (dm * dm / sdd if sdd > 1e-12 * sw else 0.0)
    return level, slope, math.sqrt(var_level)


__all__ = ["DriftEstimator", "line_fit"]
