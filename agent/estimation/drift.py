"""Drift estimators: parameters that move every step, tracked from observed transitions (s, a, s').

Where :mod:`agent.estimation.estimators` waits for one change point, these follow a parameter that
drifts. Every estimator fits a *local-linear* model ``value(t) = level + slope * (t - T)`` around the
latest transition ``T``, with exponential forgetting: a transition ``k`` steps old weighs
``0.5 ** (k / half_life)``. :meth:`DriftEstimator.params` is the level (the params of the last observed
transition; ``ahead=k`` extrapolates ``k`` steps), :meth:`DriftEstimator.trend` the slope per step.
Time is the number of ``observe`` calls since the start or the last :meth:`DriftEstimator.reset`
(a transition that carries no information still advances the clock), or the episode step passed as
``observe(..., t=step)``: for a schedule that restarts with every episode (NS-Gym's reset restores the
start params) the estimator can then be kept across episodes, and a transition weighs
``0.5 ** (|T - t| / half_life)``, a local-linear regression in episode time.

* FrozenLake and Cliff Walking (:class:`TabularDrift`): one drifting probability (the lake's
  intended-move ``p``, the cliff's slip ``p``). Each transition is reduced to the set of outcome slots
  whose cell is the one observed; its probability is affine in the drifting value, so the weighted
  log-likelihood is concave in (level, slope) and a damped Newton maximises it. An ambiguous outcome
  (intended and slip moves into the same cell) enters as the sum of its slots' probabilities, never as
  a count of one slot. On the lake the slip split (``q1 / (q1 + q2)``) is ``"equal"`` (NS-Gym's and
  the paper's ``(1 - p) / 2`` each) or ``"free"`` (fitted by EM, taken as constant over the window).
  The start params are a prior of ``prior`` pseudo-transitions at time -1, forgotten like data.
* CartPole (:class:`CartPoleDrift`): the Euler step makes ``a = (theta_dot' - theta_dot) / tau`` and
  ``xacc = (x_dot' - x_dot) / tau`` exact functions of the params. Substituting gymnasium's ``temp``
  gives ``(4/3) length a = gravity sin(theta) - cos(theta) xacc`` and
  ``(masspole + masscart) xacc = ±force_mag + masspole length (theta_dot² sin - a cos)``, so one
  transition pins ``gravity`` and ``masspole`` down in closed form, given ``length``, ``masscart``
  and ``force_mag`` (taken from the start params). What the dynamics identify at all is
  ``gravity / length``, ``force_mag / total_mass`` and ``masspole length / total_mass`` (and ``tau``
  from the position update): ``length``, ``masscart`` and ``force_mag`` cannot be told apart from the
  two estimated keys. Each per-transition value carries a variance from ``noise_floor`` (float32
  observations give ~1e-7), and a precision-weighted local-linear regression with forgetting turns
  them into level and slope; near ``theta = 0`` gravity is unidentified and such transitions weigh
  next to nothing.

Built through the registry: ``agent.envs.make_drift_estimator(env, params0, **options)`` (each spec's
``drift_estimator`` factory). Pure and synchronous: no networking, no threads, no wall clock; the same
transitions give the same numbers.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.models.cartpole import CartPoleParams
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import Tables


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


# ---------------------------------------------------------------------------------------------- tabular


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


# --------------------------------------------------------------------------------------------- CartPole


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
        """Weighted least squares of ``y = level + slope d`` (slope 0 without ``trend``): (level, slope,
        s.e. of level in units of the per-transition s.d.)."""
        sw = float(w.sum())
        if not sw > 0:
            return v0, 0.0, abs(v0) * self.prior_sd
        if not trend:
            return float(w @ y) / sw, 0.0, 1.0 / math.sqrt(sw)
        dm = float(w @ d) / sw
        ym = float(w @ y) / sw
        sdd = float(w @ ((d - dm) ** 2))
        slope = float(w @ ((d - dm) * (y - ym))) / sdd if sdd > 1e-12 * sw else 0.0
        level = ym - slope * dm
        var_level = 1.0 / sw + (dm * dm / sdd if sdd > 1e-12 * sw else 0.0)
        return level, slope, math.sqrt(var_level)

    def params(self, ahead: float = 0.0) -> CartPoleParams:
        values = self._values(ahead)
        clipped = {k: min(max(v, CARTPOLE_RANGES[k][0]), CARTPOLE_RANGES[k][1]) for k, v in values.items()}
        return replace(self.params0, **clipped)


__all__ = ["CARTPOLE_RANGES", "CLIFF_DRIFT", "LAKE_DRIFT", "CartPoleDrift", "DriftEstimator", "DriftSlots",
           "TabularDrift"]
