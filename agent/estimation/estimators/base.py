"""The transition estimators' shared parts: the estimate they announce (:class:`Estimate`), the base class
that holds the believed params (:class:`TransitionEstimator`), and the ranges estimates are clipped into."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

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


__all__ = ["Estimate", "GRAVITY_RANGE", "MASSPOLE_RANGE", "TransitionEstimator"]
