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

The package, by job: :mod:`~agent.estimation.drift.base`, :mod:`~agent.estimation.drift.tabular`,
:mod:`~agent.estimation.drift.cartpole`.
"""

from agent.estimation.drift.base import DriftEstimator, _per_key, _positive  # noqa: F401
from agent.estimation.drift.cartpole import CARTPOLE_RANGES, CartPoleDrift  # noqa: F401
from agent.estimation.drift.tabular import CLIFF_DRIFT, LAKE_DRIFT, DriftSlots, TabularDrift, _cell, _lake_split  # noqa: F401

__all__ = ["CARTPOLE_RANGES", "CLIFF_DRIFT", "CartPoleDrift", "DriftEstimator", "DriftSlots", "LAKE_DRIFT",
           "TabularDrift"]
