"""Drifting slip probabilities on tabular models (:class:`TabularDrift`; :class:`DriftSlots`: the lake's
and the cliff's outcome slots as functions of one drifting value), fitted by a damped Newton."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from agent.estimation.drift.base import DriftEstimator
from agent.models import ParamError
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import Tables


@dataclass(frozen=True)
class DriftSlots:
    """How a tabular model's outcome-slot probabilities follow one drifting value ``v``.

    ``key``: the value's name; ``value(params)``: its start value; ``split(params)``: the start slip
    split (None where there is none); ``probs(v, split)``: the slot probabilities, affine in ``v``;
    ``params(v, split, start)``: params from the value and split.
    """

    key: str
    value: Any
    split: Any
    probs: Any
    params: Any


def _lake_split(params: FrozenLakeParams) -> float:
    q1, q2 = params.slip[1], params.slip[2]
    return 0.5 if q1 + q2 <= 0 else q1 / (q1 + q2)


#: FrozenLake: slots [intended, (a+1)%4, (a-1)%4] = [p, (1-p) r, (1-p)(1-r)], r the slip split.
LAKE_DRIFT = DriftSlots(
    key="p",
    value=lambda params: params.slip[0],
    split=_lake_split,
    probs=lambda v, r: np.array([v, (1.0 - v) * r, (1.0 - v) * (1.0 - r)]),
    params=lambda v, r, start: FrozenLakeParams(desc=start.desc, slip=(v, (1.0 - v) * r, (1.0 - v) * (1.0 - r))),
)


#: The Cliff: slots [intended move, slip down] = [1 - p, p].
CLIFF_DRIFT = DriftSlots(
    key="p",
    value=lambda params: params.p,
    split=lambda params: None,
    probs=lambda v, r: np.array([1.0 - v, v]),
    params=lambda v, r, start: replace(start, p=v),
)


def _cell(state: Any) -> int:
    return int(state.cell) if hasattr(state, "cell") else int(state)


class TabularDrift(DriftEstimator):
    """A drifting slot probability by forgetting-weighted local-linear maximum likelihood.

    ``half_life``: steps after which a transition weighs half (default 40). ``trend``: fit a slope
    (default true). ``window``: the most informative transitions kept. ``prior``: pseudo-transitions
    of the start params at time -1. ``slope_sd``: s.d. per step of a Gaussian prior on the slope
    (keeps it sane on little data). ``split``: ``"equal"`` or ``"free"`` (slot models with a split only).
    """

    def __init__(self, params0: Any, slots: DriftSlots, tables: Tables, *, half_life: Any = None, trend: Any = None,
                 window: int = 400, prior: float = 5.0, slope_sd: float = 0.05, split: str = "equal") -> None:
        if split not in ("equal", "free"):
            raise ParamError("split", f"{split!r}; accepted: equal, free")
        if not (isinstance(slope_sd, int | float) and slope_sd > 0):
            raise ParamError("slope_sd", f"{slope_sd!r}: expected a number > 0")
        self.slots = slots
        self.keys = (slots.key,)
        self.default_half_life, self.default_trend = {slots.key: 40.0}, {slots.key: True}
        self.slope_sd = float(slope_sd)
        r0 = slots.split(params0)
        self.free_split = split == "free" and r0 is not None
        self.split0 = 0.5 if (r0 is not None and split == "equal") else r0
        self._nxt = tables.nxt
        k = int(tables.nxt.shape[2])
        self._full = (1 << k) - 1
        self._member = np.array([[(c >> j) & 1 for j in range(k)] for c in range(1 << k)], dtype=float)
        self.impossible = 0
        super().__init__(params0, half_life=half_life, trend=trend, window=window, prior=prior)

    def reset(self) -> None:
        super().reset()
        self._split = self.split0
        self._start = (float(self.slots.value(self.params0)), 0.0, -1)  # (level, slope, time) of the last fit

    def outcome_set(self, state: Any, action: int, next_state: Any) -> int:
        """Code of the slots whose cell is ``next_state``'s (bit j: slot j): 0 impossible, all bits no news."""
        c, c2 = _cell(state), _cell(next_state)
        if not (0 <= c < self._nxt.shape[0] and 0 <= action < self._nxt.shape[1]):
            return 0
        return sum(1 << j for j, n in enumerate(self._nxt[c, action]) if int(n) == c2)

    def _row(self, state: Any, action: int, next_state: Any) -> tuple | None:
        code = self.outcome_set(state, action, next_state)
        if code == 0:
            self.impossible += 1
        return None if code in (0, self._full) else (code,)

    def _affine(self, codes: np.ndarray, split: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Per row, P(outcome set) = u + v * value."""
        p0, p1 = self.slots.probs(0.0, split), self.slots.probs(1.0, split)
        m = self._member[codes]
        return m @ p0, m @ (p1 - p0)

    def _solve(self) -> dict[str, tuple[float, float, float]]:
        v0 = float(self.slots.value(self.params0))
        if not self._rows:
            return {self.slots.key: (v0, 0.0, math.sqrt(max(v0 * (1 - v0), 1e-4) / max(self.prior, 1.0)))}
        rows = np.array(self._rows, dtype=float)
        times, codes = rows[:, 0], rows[:, 1].astype(np.int64)
        d = times - (self.t - 1)
        key = self.slots.key
        w = self._weights(times, key)
        # the prior: start params as pseudo-transitions (value v0 observed prior * v0 times, 1 - v0 else)
        w0 = self._prior_weight(key)
        d_all = np.concatenate([d, [-float(self.t)] * 2])
        w_all = np.concatenate([w, [w0 * v0, w0 * (1.0 - v0)]])
        level0, slope, at = self._start
        level = level0 + slope * (self.t - 1 - at)  # warm start: the last fit moved on to the latest time
        for _ in range(4 if self.free_split else 1):
            u, v = self._affine(codes, self._split)
            u_all, v_all = np.concatenate([u, [0.0, 1.0]]), np.concatenate([v, [1.0, -1.0]])
            level, slope, cov = self._newton(d_all, w_all, u_all, v_all, level, slope)
            if not self.free_split:
                break
            self._split = self._em_split(codes, d, w, level, slope)
        self._start = (level, slope, self.t - 1)
        return {self.slots.key: (level, slope, math.sqrt(max(cov[0, 0], 0.0)))}

    def _newton(self, d: np.ndarray, w: np.ndarray, u: np.ndarray, v: np.ndarray, level: float,
                slope: float) -> tuple[float, float, np.ndarray]:
        """Maximise sum w log(u + v clip(level + slope d)) - slope² / (2 slope_sd²) (concave in level, slope)."""
        ridge = 1.0 / self.slope_sd**2
        trend = self.fit_trend[self.slots.key]

        def objective(a: float, b: float) -> float:
            p = np.minimum(np.maximum(a + b * d, 0.0), 1.0)
            return float(w @ np.log(np.maximum(u + v * p, 1e-300))) - 0.5 * ridge * b * b

        a, b = min(max(level, 1e-3), 1.0 - 1e-3), slope if trend else 0.0
        f = objective(a, b)
        haa, hab, hbb = 1.0, 0.0, 1.0
        for _ in range(20):
            raw = a + b * d
            inside = (raw >= 0.0) & (raw <= 1.0)
            ratio = np.where(inside, v / np.maximum(u + v * np.minimum(np.maximum(raw, 0.0), 1.0), 1e-12), 0.0)
            g1, h1 = w * ratio, w * ratio * ratio
            ga, gb = float(g1.sum()), float(g1 @ d) - ridge * b
            haa, hab, hbb = float(h1.sum()) + 1e-9, float(h1 @ d), float(h1 @ (d * d)) + ridge + 1e-9
            if trend:  # the 2x2 Newton step
                det = haa * hbb - hab * hab
                sa, sb = (hbb * ga - hab * gb) / det, (haa * gb - hab * ga) / det
            else:  # a level only: the slope stays 0
                sa, sb = ga / haa, 0.0
            if ga * sa + gb * sb < 1e-9:  # Newton decrement: at the optimum
                break
            scale = 1.0
            for _ in range(12):
                ca, cb = min(max(a + scale * sa, 0.0), 1.0), b + scale * sb
                fc = objective(ca, cb)
                if fc > f:
                    break
                scale *= 0.5
            else:
                break
            a, b, f = ca, cb, fc
        if trend:
            det = haa * hbb - hab * hab
            cov = np.array([[hbb, -hab], [-hab, haa]]) / det
        else:
            cov = np.array([[1.0 / haa]])
        return float(a), float(b), cov

    def _em_split(self, codes: np.ndarray, d: np.ndarray, w: np.ndarray, level: float, slope: float) -> float:
        """One EM step for the slip split given the fitted values, with one pseudo-count each way at the start split."""
        r = float(self._split)
        p = np.clip(level + slope * d, 0.0, 1.0)
        m = self._member[codes]
        pi = np.stack([p, (1 - p) * r, (1 - p) * (1 - r)], axis=1)
        tot = np.maximum((m * pi).sum(axis=1), 1e-300)
        e1 = float(w @ (m[:, 1] * pi[:, 1] / tot))
        e2 = float(w @ (m[:, 2] * pi[:, 2] / tot))
        r0 = float(self.split0)
        return (e1 + r0) / (e1 + e2 + 1.0)

    def params(self, ahead: float = 0.0) -> Any:
        v = min(max(self._values(ahead)[self.slots.key], 0.0), 1.0)
        split = self._split if self.free_split or self._split is None else self.split0
        return self.slots.params(v, split, self.params0)


__all__ = ["CLIFF_DRIFT", "DriftSlots", "LAKE_DRIFT", "TabularDrift"]
