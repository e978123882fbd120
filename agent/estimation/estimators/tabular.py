"""The tabular transition estimator (:class:`TabularEstimator`): slip probabilities fitted by EM on outcome
slots (:class:`SlotModel`: the lake's and the cliff's), behind a windowed GLR change test."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from agent.estimation.estimators.base import Estimate, TransitionEstimator
from agent.models import ParamError
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import Tables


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


__all__ = ["CLIFF_SLOTS", "LAKE_SLOTS", "SlotModel", "TabularEstimator"]
