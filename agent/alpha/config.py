"""How α is swept (:class:`SweepConfig`), what a sweep found (:class:`SweepResult`), and the checks of both."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from agent.models import ParamError

DEFAULT_GRID = tuple(round(0.05 * i, 2) for i in range(21))
SWEEP_ITERATIONS = 25  # iterations per decision of a sweep that is not told otherwise
DEFAULT_MAX_EPISODES = 256  # racing: episodes per α at most
# score="tables": the most searches the adaptive rounds spend, spread over the cells reachable from the
# start (FrozenLake's 6 cells: 171 each, the Cliff's 37: 32 each)
SEARCH_TOTAL = 1024
MIN_SEARCHES = 32
JACKKNIFE_GROUPS = 200  # at most this many jackknife replicates (delete-one up to 200 searches a cell)
# score="tables" with searches=None (adaptive): the first round's searches a cell, which are also the
# jackknife's groups; an α is settled once its paired difference to the leader plus TABLES_Z standard
# errors is at most ``tolerance`` (DEFAULT_TOLERANCE, in return units): it cannot be much better
ROUND_SEARCHES = 16
TABLES_Z = 2.0
DEFAULT_TOLERANCE = 0.01
EXACT_TIE = 1e-9  # score="tables" on a seed-free search: α within this of the best expected return are tied
SCORES = ("episodes", "margin", "tables", "exact", "auto")
#: How a sweep of simulated episodes picks among α it cannot tell apart (the module docstring: ties).
TIE_RULES = ("best", "smallest")


@dataclass
class SweepResult:
    """The chosen α and the evidence: mean return and standard error per α (over its episodes)."""

    alpha: float
    scores: dict[float, float]
    stderr: dict[float, float]
    episodes: dict[float, int]
    iterations: int
    wall_s: float
    rounds: int
    cancelled: bool = False
    history: list[list[float]] = field(default_factory=list)  # survivors of each round
    searches: int = 0  # searches run
    shared: int = 0  # decisions that reused a search run for another α (see :func:`play_together`)
    score: str = "episodes"  # how α were scored: "episodes" / "margin" (simulated), "tables" (a sampled policy
    # per cell evaluated exactly) or "exact" (the policy known at every cell and step, evaluated exactly)
    cells: int = 0  # score="tables": cells searched (``episodes`` then holds the most searches a cell)
    tied: list[float] = field(default_factory=list)  # the α not clearly worse than the best (docstring: ties)
    tie: bool = False  # every α scored is within one standard error of the best: the sweep cannot tell them apart

    def to_dict(self) -> dict[str, Any]:
        return {"alpha": self.alpha, "scores": {str(a): s for a, s in self.scores.items()},
                "stderr": {str(a): s for a, s in self.stderr.items()},
                "episodes": {str(a): n for a, n in self.episodes.items()}, "iterations": self.iterations,
                "wall_s": self.wall_s, "rounds": self.rounds, "cancelled": self.cancelled,
                "searches": self.searches, "shared": self.shared, "score": self.score, "cells": self.cells,
                "tied": self.tied, "tie": self.tie}

def check_racing(racing: float | None, episodes: int, max_episodes: int) -> None:
    """Reject racing options out of range (a ``ParamError`` naming the option and the accepted range)."""
    if racing is None:
        return
    if not (math.isfinite(racing) and racing > 0):
        raise ParamError("racing", f"{racing!r} is outside the accepted range (0, inf)")
    if max_episodes < episodes:
        raise ParamError("max_episodes", f"{max_episodes!r} is outside the accepted range [episodes = {episodes}, inf)")


def check_score(score: str, tabular: bool | None, racing: float | None = None, searches: int | None = None,
                tolerance: float = DEFAULT_TOLERANCE, has_margin: bool | None = None) -> str:
    """The scoring rule ``score`` resolves to ("auto" → "tables" on a ``tabular`` model, else "margin" on a
    model with a ``margin``, else "episodes"; "exact" → "episodes" with ``racing``, which prunes simulated
    episodes; ``tabular=None``: model not known yet, "auto" kept); a ``ParamError`` naming the option it
    cannot take."""
    if score not in SCORES:
        raise ParamError("score", f"{score!r}; accepted: {', '.join(SCORES)}")
    if score == "exact" and tabular is False:
        raise ParamError("score", "'exact' needs a tabular model (frozenlake, cliffwalking)")
    if score == "exact" and racing is not None:
        score = "episodes"
    if score == "auto" and tabular is not None:  # racing prunes simulated episodes: not the tables
        score = "tables" if tabular and racing is None else "margin" if has_margin else "episodes"
    if score == "tables" and tabular is False:
        raise ParamError("score", "'tables' needs a tabular model (frozenlake, cliffwalking)")
    if score == "margin" and has_margin is False:
        raise ParamError("score", "'margin' needs a model with a margin(state) (cartpole)")
    if score == "tables" and racing is not None:
        raise ParamError("racing", "prunes simulated episodes: it cannot be combined with score='tables'")
    if searches is not None and searches < 2:
        raise ParamError("searches", f"{searches!r} is outside the accepted range [2, inf)")
    if not (math.isfinite(tolerance) and tolerance >= 0.0):
        raise ParamError("tolerance", f"{tolerance!r} is outside the accepted range [0, inf)")
    return score

#: The fields of :class:`SweepConfig`: the options of a sweep a caller may give.
SWEEP_KEYS = ("grid", "iterations", "episodes", "horizon", "time_budget_s", "halving", "share", "racing",
              "max_episodes", "score", "searches", "tolerance", "ties")
#: The :class:`~agent.envs.Preset` field that fills each option a preset sets.
PRESET_FIELDS = {"grid": "sweep_grid", "iterations": "sweep_iterations", "episodes": "sweep_episodes",
                 "horizon": "sweep_horizon", "score": "sweep_score", "ties": "sweep_ties"}


@dataclass(frozen=True)
class SweepConfig:
    """How α is swept: everything :func:`~agent.alpha.select_alpha` needs besides the search, the stale Q and
    the run (seed, start, cancellation). Frozen and validated: a bad value raises :class:`ParamError` naming the
    field. :meth:`for_preset` is the one place where a preset fills in the options a caller left out.

    ``grid``: the α swept (sorted, duplicates dropped); ``iterations``: per decision of the sweep's searches;
    ``episodes``: played per survivor per round; ``horizon``: steps of a simulated episode (the model's step
    limit ends it in any case); ``time_budget_s``: the sweep stops with the best α so far (None: no limit);
    ``halving``: successive halving between rounds (else one round); ``share``: every α of an episode played
    at once (False: one α after another, the same numbers, slower); ``racing``: prune by paired z-tests at
    this z instead of halving, up to ``max_episodes`` a survivor; ``score``: :data:`SCORES` (resolved against
    the model by :meth:`resolved`); ``searches`` / ``tolerance``: the tables score's searches per cell (None:
    adaptive rounds) and when its rounds stop; ``ties``: :data:`TIE_RULES`. See the package docstring.
    """

    grid: tuple[float, ...] = DEFAULT_GRID
    iterations: int = SWEEP_ITERATIONS
    episodes: int = 8
    horizon: int = 200
    time_budget_s: float | None = None
    halving: bool = True
    share: bool = True
    racing: float | None = None
    max_episodes: int = DEFAULT_MAX_EPISODES
    score: str = "episodes"
    searches: int | None = None
    tolerance: float = DEFAULT_TOLERANCE
    ties: str = "best"

    def __post_init__(self) -> None:
        try:
            grid = tuple(sorted({float(a) for a in self.grid}))
        except (TypeError, ValueError):
            raise ParamError("grid", f"{self.grid!r}: expected numbers in [0, 1]") from None
        object.__setattr__(self, "grid", grid)
        if self.ties not in TIE_RULES:
            raise ParamError("ties", f"{self.ties!r}; accepted: {', '.join(TIE_RULES)}")
        if not grid or any(not 0.0 <= a <= 1.0 for a in grid):
            raise ParamError("grid", "α values must lie in [0, 1]")
        if self.iterations < 1:
            raise ParamError("iterations", f"{self.iterations!r} is outside the accepted range [1, inf)")
        if self.episodes < 1 or self.horizon < 1:
            raise ParamError("episodes" if self.episodes < 1 else "horizon", "must be ≥ 1")
        if self.time_budget_s is not None and not self.time_budget_s > 0:
            raise ParamError("time_budget_s", f"{self.time_budget_s!r} is outside the accepted range (0, inf)")
        check_racing(self.racing, self.episodes, self.max_episodes)
        check_score(self.score, None, self.racing, self.searches, self.tolerance)
        if self.racing is not None and not self.halving:
            raise ParamError("racing", "prunes instead of halving: it cannot be combined with halving=False "
                             "(--no-halving)")

    @classmethod
    def for_preset(cls, preset: Any, defaults: Mapping[str, Any] | None = None, **given: Any) -> SweepConfig:
        """The options ``given`` (None values are left out), then what ``preset`` (an :class:`agent.envs.Preset`,
        or None) sets (:data:`PRESET_FIELDS`), then ``defaults`` (a caller's own, e.g. the daemon's smaller
        grid), then the field defaults. An unknown option raises :class:`ParamError` naming it."""
        for key in (*given, *(defaults or {})):
            if key not in SWEEP_KEYS:
                raise ParamError(key, f"not an α-sweep option; accepted: {', '.join(SWEEP_KEYS)}")
        from_preset = {} if preset is None else {k: getattr(preset, f) for k, f in PRESET_FIELDS.items()}
        filled = {**(defaults or {}), **{k: v for k, v in from_preset.items() if v is not None},
                  **{k: v for k, v in given.items() if v is not None}}
        return cls(**filled)

    def replace(self, **changes: Any) -> SweepConfig:
        """This config with ``changes`` (validated again)."""
        return dataclasses.replace(self, **changes)

    def resolved(self, model: Any) -> SweepConfig:
        """This config with its score resolved for ``model`` (:func:`check_score`: ``"auto"`` becomes what the
        model allows; a score the model cannot take raises :class:`ParamError` naming ``score``)."""
        score = check_score(self.score, hasattr(model, "tables"), self.racing, self.searches, self.tolerance,
                            has_margin=hasattr(model, "margin"))
        return self if score == self.score else dataclasses.replace(self, score=score)

    def to_dict(self) -> dict[str, Any]:
        """The options as plain values (a JSON object)."""
        return {**dataclasses.asdict(self), "grid": list(self.grid)}


def preset_of(model: Any, preset: str = "best") -> Any:
    """The preset named ``preset`` of the registered environment ``model`` belongs to (None: not registered)."""
    from agent.envs import get, names

    name = getattr(model, "name", None)
    return get(name).preset(preset) if name in names() else None
