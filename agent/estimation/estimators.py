"""The change detector's ``estimate`` mode: parameters fitted from observed transitions (s, a, s').

An estimator never reads the true parameters. It holds the params value currently believed
(:attr:`TransitionEstimator.current`, at the start the stationary params), runs a change test of the
observed transitions against that belief, and only when the test fires *and* the new value is pinned
down does :meth:`~TransitionEstimator.observe` return an :class:`Estimate`, fitted on the transitions
after the estimated change point; the estimate then becomes the belief. Every other call returns
``None``. Pure and synchronous: no networking, no threads, no wall clock.

* CartPole (:class:`CartPoleEstimator`): the Euler step gives ``x_dot' - x_dot = tau * xacc`` and
  ``theta_dot' - theta_dot = tau * thetaacc`` exactly. With ``force_mag``, ``masscart``, ``length`` and
  ``tau`` taken as known (those of the belief), ``masspole`` is linear in the ``xacc`` equation and
  ``gravity`` linear in the ``thetaacc`` equation given ``masspole``: a closed-form start, polished by
  Gauss-Newton on both equations. Change test: a CUSUM of the log-likelihood ratio "residual s.d.
  ``ratio * floor``" against "``floor``" (a 2-D Gaussian residual in velocity units). The world is
  deterministic (residuals under the true params ~1e-15, under stale ones ~1e-3..1e-1), so it fires
  on the first changed transition; the estimate waits for ``min_transitions`` of them.
* FrozenLake (slip ``[p, q1, q2]``) and Cliff Walking (``p``) (:class:`TabularEstimator`): each
  transition is reduced to the set of outcome slots whose cell is the one observed. A set of one slot
  is an unambiguous count; a set of several (moves into walls that coincide) is a coarsened count;
  all slots (no information, e.g. Cliff's DOWN) or none (impossible under the map) are skipped.
  Change test: a windowed GLR, ``max_k 2 log LR`` of "the transitions since ``k`` follow their own
  multinomial" against "they follow the belief", over every change point ``k`` in the window, on the
  (cell, action) pairs whose slots all reach different cells (closed form). The belief is mixed with
  ``eps`` of uniform so that one observation the belief calls impossible is evidence, not proof.
  Announcement, once the test is over ``threshold`` (30): the fit (EM over every informative
  transition since the change point, s.e. from the expected Fisher information) has a pessimistic
  s.e. (each probability moved 2 s.e. towards 1/2) of at most ``max_se`` (0.03), and at least
  ``settle`` (half) of its transitions came after the test fired: the data that trip a test are by
  selection the most extreme, and an estimate resting on them alone leans towards the old belief.

The estimators also re-announce when the current belief (an earlier estimate) is found significantly
wrong by the same test; such refinements are new estimates like any other.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.models import ParamError
from agent.models.cartpole import CartPoleParams
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import Tables

#: Range estimates are clipped into (those of the cartpole spec's ``noise_keys``).
GRAVITY_RANGE = (1e-3, 1e4)
MASSPOLE_RANGE = (1e-4, 1e4)


@dataclass(frozen=True)
class Estimate:
    """One announced estimate.

    ``params``: a valid params value of :mod:`agent.models`; ``sigma``: standard error per key;
    ``n``: transitions the fit used; ``statistic``: the change test's value when it fired;
    ``change_at``: index (0-based, over all transitions passed to ``observe``) of the first transition
    attributed to the new parameters; ``t``: index of the transition at which it was announced.
    """

    params: Any
    sigma: dict[str, float]
    n: int
    statistic: float
    change_at: int = -1
    t: int = -1

    def delay(self) -> int:
        """Transitions from the estimated change point to the announcement, both included."""
        return self.t - self.change_at + 1


class TransitionEstimator:
    """Common interface. ``observe`` returns an :class:`Estimate` only when the change test fires."""

    env = ""

    def __init__(self, params: Any) -> None:
        self._current = params
        self.t = 0  # transitions passed to observe
        self.skipped = 0  # transitions that carried no usable information (or contradicted the model)
        self.episodes = 0
        self.announced: list[Estimate] = []
        self._suspected = False

    @property
    def current(self) -> Any:
        """The params value currently believed (the last announced estimate, or the start params)."""
        return self._current

    @property
    def suspected(self) -> bool:
        """True while the change test is over its threshold but the new value is not yet pinned down."""
        return self._suspected

    def observe(self, state: Any, action: int, next_state: Any) -> Estimate | None:
        raise NotImplementedError

    def reset_episode(self) -> None:
        """An episode ended: the next ``observe`` starts a new one (transitions never span episodes)."""
        self.episodes += 1

    def _announce(self, est: Estimate) -> Estimate:
        self._current = est.params
        self._suspected = False
        self.announced.append(est)
        return est


# --------------------------------------------------------------------------------------------- CartPole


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


# ---------------------------------------------------------------------------------------------- tabular


@dataclass(frozen=True)
class SlotModel:
    """How a tabular model's params set the probabilities of its outcome slots, and back.

    ``probs(params)``: the slot probabilities; ``params(pi, current)``: params from fitted ones;
    ``sigma``: ``(name, index)`` of each announced standard error (index 0: the first slot's,
    from the fit's full covariance; k > 0: slot k's); ``gate``: the indices whose s.e. must be
    below ``max_se`` before an estimate is announced.
    """

    probs: Any
    params: Any
    sigma: tuple[tuple[str, int], ...]
    gate: tuple[int, ...]


#: FrozenLake: slots [intended, (a+1)%4, (a-1)%4] carry the slip vector itself.
LAKE_SLOTS = SlotModel(
    probs=lambda params: params.slip,
    params=lambda pi, current: FrozenLakeParams(desc=current.desc, slip=tuple(float(v) for v in pi)),
    sigma=(("p", 0), ("q1", 1), ("q2", 2)), gate=(0, 1, 2))

#: The Cliff: slots [intended move, slip down] with probabilities [1 - p, p] (the grid is the belief's).
CLIFF_SLOTS = SlotModel(
    probs=lambda params: (1.0 - params.p, params.p),
    params=lambda pi, current: replace(current, p=float(pi[1])), sigma=(("p", 1),), gate=(1,))


def _cell(state: Any) -> int:
    return int(state.cell) if hasattr(state, "cell") else int(state)


class TabularEstimator(TransitionEstimator):
    """Slip probabilities from outcome counts; windowed multinomial GLR change test.

    ``threshold``: alarm level of ``max_k 2 log LR`` (a chi-square-like scale; 2 dof on the lake,
    1 on the cliff). ``max_se``: the largest standard error an announced probability may have.
    ``min_count``: fewest informative transitions an estimate uses. ``eps``: weight of uniform mixed
    into the belief for the test. ``window``: informative transitions the test looks back over.

    The test uses only (cell, action) pairs whose slots all reach different cells: keeping the
    unambiguous outcomes of a partly ambiguous pair and dropping its coarsened ones would select on
    the outcome and bias the counts. The fit uses every informative transition (EM), which is sound
    because which slots coincide depends on (cell, action) only.
    """

    def __init__(
        self,
        params: Any,
        slots: SlotModel,
        tables: Tables,
        *,
        threshold: float = 30.0,
        max_se: float = 0.03,
        min_count: int = 10,
        settle: float = 0.5,
        eps: float = 1e-3,
        window: int = 1000,
    ) -> None:
        super().__init__(params)
        if not (
            threshold > 0 and 0 < max_se <= 1 and min_count >= 1 and 0 <= settle < 1 and 0 < eps < 1 and window >= 10
        ):
            raise ParamError(
                "estimator",
                "need threshold > 0, 0 < max_se <= 1, min_count >= 1, 0 <= settle < 1, 0 < eps < 1, window >= 10",
            )
        self.slots = slots
        self.threshold, self.max_se, self.min_count = float(threshold), float(max_se), int(min_count)
        self.settle = float(settle)
        self._alarm = -1  # buffer position at which the test went over its threshold (-1: it is not)
        self.eps, self.window = float(eps), int(window)
        nxt = tables.nxt
        self._nxt = nxt
        k = self._k = int(nxt.shape[2])
        self._codes = 1 << k  # outcome-set codes: bit j set when slot j leads to the observed cell
        self._full = self._codes - 1
        # partition type of each (cell, action): the code of its block of coinciding slots (0: none
        # coincide; full: all coincide, no information). Only one block of >= 2 can exist for k <= 3.
        ptype = np.zeros(nxt.shape[:2], dtype=np.int64)
        for c in range(nxt.shape[0]):
            for a in range(nxt.shape[1]):
                for j in range(k):
                    block = sum(1 << i for i in range(k) if nxt[c, a, i] == nxt[c, a, j])
                    if block & (block - 1):
                        ptype[c, a] = block
        self._ptype = ptype
        # member[c, j]: slot j is in outcome set c
        self._member = np.array([[(c >> j) & 1 for j in range(k)] for c in range(self._codes)], dtype=float)
        # cumulative counts over the buffer: _tc[j, i] test counts of slot j in entries < i; _cum[i] the
        # counts per outcome-set code (columns 0..codes-1) and per partition type (codes..2 codes-1)
        self._col_type = self._codes
        self.impossible = 0
        self._cap = 2 * self.window
        self._tc = np.zeros((k, self._cap + 1), dtype=np.int64)
        self._cum = np.zeros((self._cap + 1, 2 * self._codes), dtype=np.int64)
        m = np.arange(self._cap + 1, dtype=float)
        self._xlogx = m * np.log(np.maximum(m, 1.0))
        self._tix = np.zeros(self._cap, dtype=np.int64)
        self._n = 0
        self._em_start: list[float] | None = None
        self._set_belief(params)

    # belief as outcome-slot probabilities
    def _probs_of(self, params: Any) -> np.ndarray:
        return np.asarray(self.slots.probs(params), dtype=float)

    def _set_belief(self, params: Any) -> None:
        pi = self._probs_of(params)
        self._log_pi0 = np.log((1.0 - self.eps) * pi + self.eps / self._k)

    def _params_of(self, pi: np.ndarray) -> Any:
        pi = np.clip(pi, 0.0, 1.0)
        pi = pi / pi.sum()
        return self.slots.params(pi, self._current)

    def outcome_set(self, state: Any, action: int, next_state: Any) -> int:
        """Code of the slots whose cell is ``next_state``'s: 0 impossible, all bits uninformative."""
        c, a, c2 = _cell(state), int(action), _cell(next_state)
        if not (0 <= c < self._nxt.shape[0] and 0 <= a < self._nxt.shape[1]):
            return 0
        row = self._nxt[c, a]
        return sum(1 << j for j in range(self._k) if int(row[j]) == c2)

    def _keep(self, start: int) -> None:
        """Keep buffer entries start..n-1 (re-based cumulative counts)."""
        n = self._n
        self._cum[: n - start + 1] = self._cum[start : n + 1] - self._cum[start]
        self._tc[:, : n - start + 1] = self._tc[:, start : n + 1] - self._tc[:, start : start + 1]
        self._tix[: n - start] = self._tix[start:n]
        self._n = n - start
        if self._alarm >= 0:
            self._alarm = max(0, self._alarm - start)

    def observe(self, state: Any, action: int, next_state: Any) -> Estimate | None:
        idx = self.t
        self.t += 1
        code = self.outcome_set(state, action, next_state)
        if code == 0:
            self.impossible += 1
            self.skipped += 1
            return None
        if code == self._full:
            self.skipped += 1
            return None
        ptype = int(self._ptype[_cell(state), int(action)])
        if self._n == self._cap:
            self._keep(self._n - self.window)
        n = self._n
        row = self._cum[n + 1]
        row[:] = self._cum[n]
        row[code] += 1
        row[self._col_type + ptype] += 1
        self._tc[:, n + 1] = self._tc[:, n]
        if ptype == 0:
            self._tc[code.bit_length() - 1, n + 1] += 1  # test data: a pair whose slots all differ
        self._tix[n] = idx
        self._n = n + 1
        if ptype != 0 and not self._suspected:
            return None  # no new test evidence
        return self._try_announce(idx)

    def statistic(self) -> tuple[float, int]:
        """``(max_k 2 log LR, argmax k)`` over change points in the window (k: buffer position)."""
        n = self._n
        lo = max(0, n - self.window)
        seg = self._tc[:, n : n + 1] - self._tc[:, lo:n]  # column j: test counts of entries lo+j .. n-1
        xl = self._xlogx
        llr = xl.take(seg).sum(axis=0) - xl.take(seg.sum(axis=0)) - self._log_pi0 @ seg
        j = int(np.argmax(llr))
        return 2.0 * float(llr[j]), lo + j

    def _try_announce(self, idx: int) -> Estimate | None:
        if self._n == 0:
            return None
        stat, k = self.statistic()
        if stat <= self.threshold:
            self._suspected = False
            self._em_start = None
            self._alarm = -1
            return None
        if not self._suspected:
            self._suspected = True
            self._alarm = self._n - 1
        if self._n - self._alarm < self.settle * (self._n - k):
            return None  # most of the fit would be the data that tripped the test: biased towards the belief
        seg = (self._cum[self._n] - self._cum[k]).astype(float)
        codes = seg[: self._col_type]
        types = seg[self._col_type :]
        total = int(codes.sum())
        if total < self.min_count:
            return None
        pi, se, gate = self._fit(codes, types)
        sigma = {name: float(se[k]) for name, k in self.slots.sigma}
        if float(np.max(gate[list(self.slots.gate)])) > self.max_se:
            return None
        est = Estimate(
            params=self._params_of(pi),
            sigma={k_: float(v) for k_, v in sigma.items()},
            n=total,
            statistic=stat,
            change_at=int(self._tix[k]),
            t=idx,
        )
        self._keep(k)  # the regime starts at the change point
        self._set_belief(est.params)
        self._em_start = None
        self._alarm = -1
        return self._announce(est)

    def _blocks(self, ptype: int) -> list[int]:
        """The outcome-set codes of a partition type (its coinciding block plus the other slots)."""
        rest = [1 << j for j in range(self._k) if not (ptype >> j) & 1]
        return ([ptype] if ptype else []) + rest

    def _fit(self, codes: np.ndarray, types: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MLE of the slot probabilities from outcome-set counts (EM for coarsened ones), its s.e.,
        and a pessimistic s.e. for the announcement gate (see :meth:`_try_announce`)."""
        k = self._k
        sets = [
            (tuple(j for j in range(k) if (c >> j) & 1), float(codes[c])) for c in range(1, self._full) if codes[c] > 0
        ]
        total = sum(n for _, n in sets)
        if all(len(m) == 1 for m, _ in sets):
            pi = [0.0] * k
            for m, n in sets:
                pi[m[0]] += n / total
        else:  # EM, warm-started from the last fit (counts change by one between calls)
            prev = self._em_start
            if prev is None:
                prev = [0.0] * k
                for m, n in sets:
                    for j in m:
                        prev[j] += n / len(m)
            pi = [(v * total + 0.5) / (sum(prev) * total + 0.5 * k) for v in prev]
            for _ in range(3000):
                e = [0.0] * k
                for m, n in sets:
                    tot = sum(pi[j] for j in m)
                    for j in m:
                        e[j] += n * pi[j] / tot
                new = [v / total for v in e]
                delta = max(abs(a - b) for a, b in zip(new, pi, strict=True))
                pi = new
                if delta < 1e-11:
                    break
            self._em_start = pi
        pi_a = np.array(pi)
        # standard errors: inverse expected Fisher information of the coarsened multinomial (each
        # transition's partition known), at the MLE pulled half a count off the boundary
        pt = (pi_a * total + 0.5) / (total + 0.5 * k)
        se = self._se(pt, types)
        # gate: the s.e. the estimate would have if each slot were 2 s.e. nearer 1/2. Gating on the
        # s.e. at the estimate itself announces early exactly when the estimate is near 0 or 1 by
        # chance, which biases announced values towards the boundary.
        worse = np.where(pt < 0.5, np.minimum(pt + 2 * se, 0.5), np.maximum(pt - 2 * se, 0.5))
        gate = se * np.sqrt(worse * (1 - worse) / (pt * (1 - pt)))
        return pi_a, se, gate

    def _se(self, pt: np.ndarray, types: np.ndarray) -> np.ndarray:
        k = self._k
        info = np.zeros((k - 1, k - 1))
        for ptype in range(self._codes - 1):
            if types[ptype] <= 0:
                continue
            for block in self._blocks(ptype):
                m = self._member[block]
                g = m[1:] - m[0]  # d P(block) / d pi_j for the free slots j = 1..k-1
                info += types[ptype] * np.outer(g, g) / float(m @ pt)
        cov = np.linalg.pinv(info)
        se = np.empty(k)
        se[0] = math.sqrt(max(float(cov.sum()), 0.0))
        se[1:] = np.sqrt(np.maximum(np.diag(cov), 0.0))
        return se


# ------------------------------------------------------------------------------------------------ factory


__all__ = ["CLIFF_SLOTS", "LAKE_SLOTS", "CartPoleEstimator", "Estimate", "SlotModel", "TabularEstimator",
           "TransitionEstimator"]
