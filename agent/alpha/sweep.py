"""``select_alpha``: the α sweep, dispatched to the scoring its :class:`~agent.alpha.config.SweepConfig` names."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from agent.alpha.config import SweepConfig, SweepResult, preset_of
from agent.alpha.episodes import EpisodeSweep
from agent.alpha.exact import exact_sweep, seed_free_from
from agent.alpha.tables import TablesSweep
from agent.pamcts import QFn
from agent.search.types import Budget


def select_alpha(search: Any, q_fn: QFn, config: SweepConfig | None = None, *, seed: int = 0,
                 start: tuple[Any, int] | None = None, cancelled: Callable[[], bool] | None = None,
                 preset: str = "best", **options: Any) -> SweepResult:
    """Sweep α with PA-MCTS on ``search``'s model, as ``config`` says.

    ``config`` None: the :class:`SweepConfig` of ``options`` (its fields) filled in by the ``preset`` of the
    environment the model is registered as (:meth:`SweepConfig.for_preset`); with a ``config``, ``options``
    change it. The run: ``seed`` (common random numbers: the same seed gives the same α), ``start`` (every
    episode is played from this ``(state, t)`` instead of the start state) and ``cancelled()`` (polled between
    episodes and searches: a newer change cancels a running sweep). The scores (the package docstring):
    ``"tables"`` and ``"exact"`` are exact where the search is seed-free (:func:`exact_sweep`); ``"tables"``
    elsewhere samples a policy per cell (:class:`TablesSweep`); ``"exact"`` elsewhere, ``"episodes"`` and
    ``"margin"`` play simulated episodes (:class:`EpisodeSweep`).
    """
    if config is None:
        config = SweepConfig.for_preset(preset_of(search.model, preset), **options)
    elif options:
        config = config.replace(**options)
    config = config.resolved(search.model)
    if getattr(search, "reuse", False):  # the planner keeps its graph between decisions; a sweep searches afresh
        search = search.fresh()
    if config.score in ("tables", "exact") and seed_free_from(search, start, Budget(iterations=config.iterations)):
        return exact_sweep(search, q_fn, config, start, cancelled)
    if config.score == "exact":  # a search that is not seed-free: its policy is known only where it plays
        config = config.replace(score="episodes")
    if config.score == "tables":
        return TablesSweep(search, q_fn, config, seed, start, cancelled).run()
    return EpisodeSweep(search, q_fn, config, seed, start, cancelled).run()


__all__ = ["select_alpha"]
