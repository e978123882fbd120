"""Plain records shared by every search: configuration, budget and per-decision result."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from agent.models.base import GAMMA, ParamError


@dataclass(frozen=True)
class SearchConfig:
    """UCT settings. ``c`` is the UCB1 exploration constant; depth counts tree + rollout steps."""

    c: float = 1.0
    gamma: float = GAMMA
    max_depth: int = 500
    selection: str = "ucb1"
    leaf: str = "rollout"  # "rollout" (default rollout policy) or "zero"
    rollout: str = "uniform"  # "uniform", or "table" (tabular: a per-cell action distribution)
    share: str = "none"  # "none" (closed-loop tree), "cell-step" or "cell" (tabular transpositions)

    def __post_init__(self) -> None:
        if not (self.c >= 0.0 and np.isfinite(self.c)):
            raise ParamError("c", f"{self.c!r} is outside the accepted range [0, inf)")
        if not 0.0 <= self.gamma <= 1.0:
            raise ParamError("gamma", f"{self.gamma!r} is outside the accepted range [0, 1]")
        if not 1 <= self.max_depth <= 100_000:
            raise ParamError("max_depth", f"{self.max_depth!r} is outside the accepted range [1, 100000]")
        if self.selection not in ("ucb1",):
            raise ParamError("selection", f"{self.selection!r}; accepted: ucb1")
        if self.leaf not in ("rollout", "zero"):
            raise ParamError("leaf", f"{self.leaf!r}; accepted: rollout, zero")
        if self.share not in ("none", "cell-step", "cell"):
            raise ParamError("share", f"{self.share!r}; accepted: none, cell-step, cell")
        if self.rollout not in ("uniform", "table"):
            raise ParamError("rollout", f"{self.rollout!r}; accepted: uniform, table")


@dataclass(frozen=True)
class Budget:
    """Stop after ``iterations`` or when ``ms`` of wall clock have passed (whichever comes first)."""

    iterations: int | None = None
    ms: float | None = None

    def __post_init__(self) -> None:
        if self.iterations is None and self.ms is None:
            raise ParamError("budget", "give iterations or ms")
        if self.iterations is not None and not 0 <= self.iterations <= 100_000_000:
            raise ParamError("iterations", f"{self.iterations!r} is outside the accepted range [0, 1e8]")
        if self.ms is not None and not (0.0 < self.ms <= 3_600_000.0):
            raise ParamError("budget_ms", f"{self.ms!r} is outside the accepted range (0, 3600000]")

    def deadline(self, start: float) -> float:
        """Absolute ``time.perf_counter()`` deadline, or +inf without a time budget."""
        return start + self.ms / 1000.0 if self.ms is not None else float("inf")


@dataclass
class SearchResult:
    """Root statistics of one search: what PA-MCTS mixes with Q."""

    visits: np.ndarray  # per root action
    values: np.ndarray  # Ḡ(s, a): mean discounted return; NaN for unvisited actions
    iterations: int
    elapsed_ms: float
    model_steps: int = 0
    nodes: int = 0
    max_depth: int = 0
    extra: dict = field(default_factory=dict)


def now() -> float:
    return time.perf_counter()
