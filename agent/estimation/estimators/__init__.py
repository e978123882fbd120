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

The package, by job: :mod:`~agent.estimation.estimators.base`, :mod:`~agent.estimation.estimators.cartpole`,
:mod:`~agent.estimation.estimators.tabular`.
"""

from agent.estimation.estimators.base import GRAVITY_RANGE, MASSPOLE_RANGE, Estimate, TransitionEstimator  # noqa: F401
from agent.estimation.estimators.cartpole import CartPoleEstimator, _CartFit, _cartpole_acc  # noqa: F401
from agent.estimation.estimators.tabular import CLIFF_SLOTS, LAKE_SLOTS, SlotModel, TabularEstimator, _cell  # noqa: F401

__all__ = ["CLIFF_SLOTS", "CartPoleEstimator", "Estimate", "GRAVITY_RANGE", "LAKE_SLOTS", "MASSPOLE_RANGE",
           "SlotModel", "TabularEstimator", "TransitionEstimator"]
