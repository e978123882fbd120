"""Plain records shared by every search: configuration, budget and per-decision result."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agent.models.base import GAMMA, ParamError

#: How a decision is checked against the stale policy (:attr:`SearchConfig.guard`).
GUARDS = ("none", "fortified")


@dataclass(frozen=True)
class SearchConfig:
    """UCT settings. ``c`` is the UCB1 exploration constant; depth counts tree + rollout steps."""

    c: float = 1.0
    gamma: float = GAMMA
    max_depth: int = 500
    selection: str = "ucb1"  # or "ucb1-normalized" (compiled models): values scaled by the tree's min and max
    leaf: str = "rollout"  # "rollout" (default rollout policy), "zero", or "bootstrap" (compiled models)
    rollout: str = "uniform"  # "uniform", "table" (tabular: per-cell), "greedy" / "reach" (compiled: stale Q)
    share: str = "none"  # "none" (closed-loop tree), "cell-step" or "cell" (tabular transpositions)
    rollout_depth: int = 20  # leaf="bootstrap": rollout steps before the stale Q values the state reached
    epsilon: float = 0.1  # rollout="greedy": probability of a uniform action instead of the stale Q's argmax
    tree_depth: int | None = None  # compiled models: the tree grows no deeper (a leaf there is evaluated again)
    repeat: int = 1  # compiled models: every edge and rollout action is held for this many steps
    rollout_repeat: int | None = None  # compiled models: a greedy rollout's action is held this long (None: repeat)
    uniform_repeat: int | None = None  # compiled models: a uniform rollout's action is held this long (None: repeat)
    # compiled deterministic models with a stale Q: "fortified" keeps a plan that the stale policy completes and
    # leaves it only for a search's plan that returns at least as much on the model (a fortified rollout); searched
    # without one, it keeps the best trajectory the searches found (the plan followed or the search's best)
    guard: str = "none"

    def __post_init__(self) -> None:
        if not (self.c >= 0.0 and np.isfinite(self.c)):
            raise ParamError("c", f"{self.c!r} is outside the accepted range [0, inf)")
        if not 0.0 <= self.gamma <= 1.0:
            raise ParamError("gamma", f"{self.gamma!r} is outside the accepted range [0, 1]")
        if not 1 <= self.max_depth <= 100_000:
            raise ParamError("max_depth", f"{self.max_depth!r} is outside the accepted range [1, 100000]")
        if self.selection not in ("ucb1", "ucb1-normalized", "ucb1-siblings"):
            raise ParamError("selection", f"{self.selection!r}; accepted: ucb1, ucb1-normalized, ucb1-siblings")
        if self.leaf not in ("rollout", "zero", "bootstrap"):
            raise ParamError("leaf", f"{self.leaf!r}; accepted: rollout, zero, bootstrap")
        if not 0 <= self.rollout_depth <= 100_000:
            raise ParamError("rollout_depth", f"{self.rollout_depth!r} is outside the accepted range [0, 100000]")
        if self.tree_depth is not None and not 1 <= self.tree_depth <= 100_000:
            raise ParamError("tree_depth", f"{self.tree_depth!r} is outside the accepted range [1, 100000], or None")
        if not 1 <= self.repeat <= 1000:
            raise ParamError("repeat", f"{self.repeat!r} is outside the accepted range [1, 1000]")
        if self.rollout_repeat is not None and not 1 <= self.rollout_repeat <= 1000:
            raise ParamError("rollout_repeat",
                             f"{self.rollout_repeat!r} is outside the accepted range [1, 1000], or None")
        if self.uniform_repeat is not None and not 1 <= self.uniform_repeat <= 1000:
            raise ParamError("uniform_repeat",
                             f"{self.uniform_repeat!r} is outside the accepted range [1, 1000], or None")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ParamError("epsilon", f"{self.epsilon!r} is outside the accepted range [0, 1]")
        if self.share not in ("none", "cell-step", "cell"):
            raise ParamError("share", f"{self.share!r}; accepted: none, cell-step, cell")
        if self.rollout not in ("uniform", "table", "greedy", "reach"):
            raise ParamError("rollout", f"{self.rollout!r}; accepted: uniform, table, greedy, reach")
        if self.guard not in GUARDS:
            raise ParamError("guard", f"{self.guard!r}; accepted: {', '.join(GUARDS)}")


def refuse_guard(config: SearchConfig) -> None:
    """Refuse a :attr:`SearchConfig.guard` in a search that cannot simulate the stale policy (all but the
    compiled UCT of a :class:`~agent.models.compiled.CompiledModel`)."""
    if config.guard != "none":
        raise ValueError(f"guard={config.guard!r} needs a compiled model (agent.models.compiled) and a stale Q; "
                         "accepted here: none")


@dataclass(frozen=True)
class ContinuousConfig:
    """``depth``: steps a candidate's rollout takes (its action, then the stale policy's) before the critic values
    where it got (a rollout the episode's step limit cuts first is not bootstrapped: the episode ends there);
    ``chunk``: candidates valued between two looks at the clock under a time budget; ``gamma``: the rollouts'
    discount (None: the stale critic's, which the bootstrap needs; 1 with a depth past the step limit: the episode's
    own undiscounted return, exactly, the critic never read)."""

    depth: int = 10
    chunk: int = 16
    gamma: float | None = None

    def __post_init__(self) -> None:
        if self.gamma is not None and not 0.0 < self.gamma <= 1.0:
            raise ParamError("gamma", f"{self.gamma!r} is outside the accepted range (0, 1]")
        if not 1 <= self.depth <= 10_000:
            raise ParamError("depth", f"{self.depth!r} is outside the accepted range [1, 10000]")
        if not 1 <= self.chunk <= 100_000:
            raise ParamError("chunk", f"{self.chunk!r} is outside the accepted range [1, 100000]")


def rollout_depth(config: ContinuousConfig, steps_left: int) -> int:
    """The steps a candidate's rollout takes: the config's depth, or fewer where the episode's step limit comes first
    (at least 1: the candidate's own step)."""
    return max(1, min(config.depth, int(steps_left)))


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


#: Target wall time of one compiled-kernel call under a time budget (seconds).
CHUNK_S = 0.0005
#: Time kept free before the deadline for the caller's own work (mixing, publishing).
MARGIN_S = 0.0005
#: Iterations of the first kernel call of a timed search, which measures this state's rate.
PROBE = 32


def run_anytime(run: Callable[[int], None], done: Callable[[], int], limit: int, deadline: float, rate: float,
                after: Callable[[], None] | None = None) -> float:
    """Run a compiled search ``run(n)`` (n more iterations) until ``done() >= limit`` or the deadline.

    numba has no clock, so under a time budget the kernel runs in chunks that fit in half the time
    left (and in :data:`CHUNK_S`), sized by the measured iteration rate, and stops :data:`MARGIN_S`
    before the deadline. ``after`` runs after every chunk (e.g. to grow the arrays). Returns the
    updated rate (iterations/s) for the next search.

    The rate carried over from the previous search can be far off: near CartPole's 2500-step limit
    rollouts are truncated at once and iterations run ~75x faster than at the start of the next
    episode. So each search first runs a :data:`PROBE` of a few iterations; when that measures less
    than half the carried rate, the chunks are sized on the measurement instead — a stale rate can no
    longer make one chunk overrun the budget.
    """
    timed = deadline != float("inf")
    first = True
    while done() < limit:
        todo = limit - done()
        if timed:
            t0 = now()
            left = deadline - t0 - MARGIN_S
            if left <= 1.0 / rate:
                break
            n = PROBE if first else int(rate * min(CHUNK_S, left * 0.5))
            todo = min(todo, max(1, n))
            before = done()
            run(todo)
            dt = now() - t0
            ran = done() - before
            if ran > 0 and dt > 0:
                measured = ran / dt
                # A probe far slower than the carried rate replaces it; otherwise smooth (noisy chunks).
                rate = measured if (first and measured < 0.5 * rate) else 0.7 * rate + 0.3 * measured
            first = False
        else:
            run(todo)
        if after is not None:
            after()
    return rate


class Search(Protocol):
    """What PA-MCTS and the α sweep need of a search bound to one model.

    The compiled UCT (:class:`agent.search.uct.UCTSearch`), the Bellman search
    (:class:`agent.search.dp.BellmanSearch`) and the reference UCT
    (:class:`agent.search.reference.ReferenceSearch`) all provide it.
    """

    model: Any  # agent.models.base.Model
    config: SearchConfig

    def search(self, state: Any, t: int, budget: Budget, seed: int, deadline: float | None = None) -> SearchResult:
        """Root statistics of a search from ``state`` at episode step ``t`` within ``budget``."""

    def warm_up(self) -> None:
        """Compile (or load from the cache) whatever the first search would, so it is not timed."""
