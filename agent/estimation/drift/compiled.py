"""Drifting parameters of a compiled model (:class:`CompiledDrift`): each transition solved for them through
the model's own compiled ``step``, then the local-linear fit with forgetting of :class:`DriftEstimator`.

Any :class:`~agent.models.compiled.CompiledModel` whose params pack into its ``fp`` array: a transition
``(s, a, s')`` gives the residual ``step(θ, s, a) - s'``; a few Gauss-Newton steps on it, with the Jacobian
by finite differences in relative units (``θ_k = θ_k,ref · (1 + u_k)``) and a ridge that leaves an
unidentified direction at its reference, give that transition's value of every drifting key and its
variance (``noise_floor``² times the diagonal of the inverse normal matrix). A key a transition says
nothing about (MountainCar's ``force`` when the action is "no push") gets an infinite variance and no
weight. The reference is the current estimate, so the linearisation stays local while the params drift.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from agent.estimation.drift.base import DriftEstimator
from agent.models import ParamError

#: Relative finite-difference step of the Jacobian.
_FD = 1e-6
#: Ridge of the normal equations, relative to their scale.
_RIDGE = 1e-10
#: A Gauss-Newton step this small (in relative units) ends the iterations.
_CONVERGED = 1e-10


class CompiledDrift(DriftEstimator):
    """Drifting ``keys`` of a compiled model, given the model factory ``model_of(params)``.

    Defaults: every key a line (``trend``) with ``half_life`` 8 steps; ``noise_floor`` 1e-9 (NS-Gym's
    planning env carries the float64 state). ``ranges``: ``{key: (lo, hi)}`` the estimates are clipped into.
    """

    def __init__(self, params0: Any, model_of: Callable[[Any], Any], keys: tuple[str, ...], *,
                 ranges: dict[str, tuple[float, float]] | None = None, half_life: Any = None, trend: Any = None,
                 window: int = 64, prior: float = 1.0, prior_sd: float = 0.5, noise_floor: float = 1e-9,
                 newton_steps: int = 3) -> None:
        if not (isinstance(noise_floor, int | float) and noise_floor > 0):
            raise ParamError("noise_floor", f"{noise_floor!r}: expected a number > 0")
        if not (isinstance(prior_sd, int | float) and prior_sd > 0):
            raise ParamError("prior_sd", f"{prior_sd!r}: expected a number > 0")
        self.keys = tuple(keys)
        self.default_half_life = {k: 8.0 for k in self.keys}
        self.default_trend = {k: True for k in self.keys}
        self.model_of = model_of
        self.ranges = dict(ranges or {})
        self.noise_floor, self.prior_sd, self.newton_steps = float(noise_floor), float(prior_sd), int(newton_steps)
        model0 = model_of(params0)
        self.env = model0.name
        self._step, self._fp0 = model0.dynamics.step, model0.fp
        self._slots = self._fp_slots(params0)
        from agent.estimation.drift import ridged  # numba: not at the CLI's start

        self._ridged = ridged
        ridged.warm_up()
        super().__init__(params0, half_life=half_life, trend=trend, window=window, prior=prior)

    def _fp_slots(self, params0: Any) -> np.ndarray | None:
        """Where each key sits in the model's ``fp`` array as it is, if every key does (then a prediction
        writes the values there instead of building params and a model); None otherwise."""
        fp0 = self._fp0
        slots = []
        for k in self.keys:
            v = float(getattr(params0, k)) or 1e-9
            try:
                fp = self.model_of(dataclasses.replace(params0, **{k: v * 1.03125})).fp
            except ParamError:
                return None
            moved = np.flatnonzero(fp != fp0)
            if moved.size != 1 or fp[moved[0]] != v * 1.03125 or fp0[moved[0]] != float(getattr(params0, k)):
                return None
            slots.append(int(moved[0]))
        return np.array(slots, dtype=np.int64)

    def _predict(self, at: np.ndarray, s: np.ndarray, action: int) -> np.ndarray:
        """The model's next state from ``s`` under ``action`` with the drifting keys at ``at`` (in key order)."""
        out = np.empty_like(s)
        if self._slots is not None:
            fp = self._fp0.copy()
            fp[self._slots] = at
            self._step(fp, s, action, out)
            return out
        model = self.model_of(dataclasses.replace(self.params0, **dict(zip(self.keys, at.tolist(), strict=True))))
        model.dynamics.step(model.fp, s, action, out)
        return out

    def _row(self, state: Any, action: int, next_state: Any) -> tuple | None:
        try:
            return self._solve_transition(state, action, next_state)
        except ParamError:  # an iterate the params refuse (a transition the model cannot explain): no row
            return None

    def _solve_transition(self, state: Any, action: int, next_state: Any) -> tuple | None:
        """The drifting keys' values and variances that explain one transition (Gauss-Newton); None: none do."""
        s = np.asarray(state, dtype=np.float64)
        target = np.asarray(next_state, dtype=np.float64)
        ref = self._values(0.0) if self.used else {k: float(getattr(self.params0, k)) for k in self.keys}
        ref = {k: v if v != 0.0 else 1e-9 for k, v in ref.items()}
        ref_arr = np.array([ref[k] for k in self.keys])
        u = np.zeros(len(self.keys))
        normal = np.zeros((len(self.keys), len(self.keys)))
        for _ in range(self.newton_steps):
            at = ref_arr * (1.0 + u)
            base = self._predict(at, s, action)
            jac = np.empty((s.shape[0], len(self.keys)))
            for i in range(len(self.keys)):
                bumped = at.copy()
                bumped[i] = at[i] * (1.0 + _FD)
                jac[:, i] = (self._predict(bumped, s, action) - base) / (_FD * (1.0 + u[i]))
            normal = jac.T @ jac
            step = self._ridged.solve_ridged(normal, (jac.T @ (target - base)).reshape(-1, 1), _RIDGE)[:, 0]
            u = u + step
            if not np.all(np.isfinite(u)) or np.any(u <= -1.0):  # no value of a key's sign explains it
                return None
            if np.abs(step).max() < _CONVERGED:
                break
        if not np.any(normal.diagonal() > 0):
            return None
        scale = max(float(np.trace(normal)), 1e-300)
        var = np.diag(self._ridged.solve_ridged(normal, np.eye(len(self.keys)), _RIDGE)) * self.noise_floor**2
        row: list[float] = []
        for i, k in enumerate(self.keys):
            identified = normal[i, i] > _RIDGE * scale * 1e3
            row += [ref[k] * (1.0 + u[i]), float(var[i]) * ref[k] ** 2 if identified else math.inf]
        return tuple(row)

    def _solve(self) -> dict[str, tuple[float, float, float]]:
        out = {}
        rows = np.array(self._rows, dtype=float).reshape(-1, 1 + 2 * len(self.keys))
        now = float(self.t - 1)
        for j, key in enumerate(self.keys):
            v0 = float(getattr(self.params0, key))
            w0 = self._prior_weight(key) / (self.prior_sd * max(abs(v0), 1e-9)) ** 2
            out[key] = self._ridged.fit_key(rows[:, 0], rows[:, 1 + 2 * j], rows[:, 2 + 2 * j], now, self.decay[key],
                                            w0, v0, self.fit_trend[key], self.prior_sd)
        return out

    def params(self, ahead: float = 0.0) -> Any:
        values = self._values(ahead)
        clipped = {k: min(max(v, self.ranges[k][0]), self.ranges[k][1]) if k in self.ranges else v
                   for k, v in values.items()}
        return dataclasses.replace(self.params0, **clipped)


def compiled_drift(model_of: Callable[[Any], Any], keys: tuple[str, ...],
                   ranges: dict[str, tuple[float, float]] | None = None) -> Callable[..., CompiledDrift]:
    """The ``EstimationSpec.drift_estimator`` factory of a compiled model: :class:`CompiledDrift` over ``keys``."""

    def make(params: Any, **options: Any) -> CompiledDrift:
        return CompiledDrift(params, model_of, keys, ranges=ranges, **options)

    return make


__all__ = ["CompiledDrift", "compiled_drift"]
