"""A PA-MCTS planner for any registered environment: the search on the up-to-date model and the stale Q."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from agent.envs import get as get_env
from agent.envs.spec import EnvSpec, Preset
from agent.models.base import ParamError
from agent.pamcts import Planner
from agent.search.types import SearchConfig


@dataclasses.dataclass(frozen=True)
class SearchChoice:
    """The search options in force once a preset has filled those a user left out."""

    backup: str = "mean"
    reuse: bool = False
    gamma: float | None = None
    iteration_cap: int | None = None  # see Preset.iteration_cap
    leaf: str = "bound"  # the Bellman search's leaf estimate (agent.search.dp.LEAVES)


def check_iteration_cap(cap: int | None) -> None:
    """ParamError naming ``iteration_cap`` unless it is None or an integer in [0, 1e8] (0: no cap)."""
    if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or not 0 <= cap <= 100_000_000):
        raise ParamError("iteration_cap", f"{cap!r} is outside the accepted range [0, 1e8]")


def choose_search(spec: EnvSpec, preset: str = "best", *, backup: str | None = None, reuse: bool | None = None,
                  gamma: float | None = None, iteration_cap: int | None = None, leaf: str | None = None,
                  mean_only: bool = False) -> SearchChoice:
    """Fill the search options not given (None) from ``spec``'s preset named ``preset``.

    ``mean_only``: the caller asked for an option of the averaged-returns search (a rollout policy,
    transposition sharing), so the backup defaults to ``"mean"``. The preset's ``reuse``, ``gamma``, ``leaf``
    and ``iteration_cap`` apply only when its backup is the one in force; an ``iteration_cap`` given as 0
    means no cap.
    """
    check_iteration_cap(iteration_cap)
    chosen: Preset = spec.preset(preset)
    b = backup or ("mean" if mean_only else chosen.backup)
    own = b == chosen.backup
    cap = (chosen.iteration_cap if own else None) if iteration_cap is None else (iteration_cap or None)
    if leaf is not None and b != "bellman":
        raise ParamError("leaf", "applies to the Bellman backup (its leaf estimates)")
    return SearchChoice(backup=b, reuse=bool(chosen.reuse if reuse is None and own else reuse or False),
                        gamma=gamma if gamma is not None else (chosen.gamma if own else None), iteration_cap=cap,
                        leaf=leaf or (chosen.leaf if own else "bound"))


def build_search(spec: EnvSpec, params: Any, choice: SearchChoice = SearchChoice(),
                 config: SearchConfig | None = None, c: float | None = None, max_steps: int | None = None,
                 model: Any = None) -> Any:
    """The search ``choice`` names on ``spec``'s model at ``params`` (not warmed up): the one way every entry
    point (evaluate, the daemon, the NS-Gym agent) builds a search.

    ``config``: settings over the spec's ``search_config``; ``c``: the UCB1 constant (None: the config's
    for averaged returns, the Bellman search's own ``DEFAULT_C`` for Bellman backups); ``max_steps``: the
    run's step limit, the horizon the search plans for (None: the model's own); ``model``: a model of
    ``spec`` already built (e.g. tables unrolled over a drift) to search instead of ``params``' own.
    """
    cfg = config or spec.search_config
    if choice.gamma is not None:
        cfg = dataclasses.replace(cfg, gamma=choice.gamma)
    if model is None:
        model = spec.make_model(params, max_steps)
    if choice.backup == "mean":
        if choice.reuse:
            raise ParamError("reuse", "applies to the Bellman backup (the graph of (cell, step) nodes)")
        return spec.search_on(model, cfg if c is None else dataclasses.replace(cfg, c=c))
    if choice.backup != "bellman":
        raise ParamError("backup", f"{choice.backup!r}; accepted: mean, bellman")
    if getattr(model, "tables", None) is None:
        raise ParamError("backup", f"bellman backups need a model with transition tables, not {spec.name}")
    from agent.search.dp import DEFAULT_C, BellmanSearch

    cfg = dataclasses.replace(cfg, c=DEFAULT_C if c is None else c)
    return BellmanSearch(model, cfg, reuse=choice.reuse, leaf=choice.leaf)


def make_planner(env: str, params: Any = None, *, alpha: float | None = None, q: str | None = "dqn",
                 checkpoint: str | None = None, config: SearchConfig | None = None,
                 sets: Mapping[str, str] | None = None, preset: str = "best", backup: str | None = None,
                 reuse: bool | None = None, gamma: float | None = None, leaf: str | None = None,
                 max_steps: int | None = None) -> Planner:
    """The planner that decides on ``env`` at ``params`` (or ``--set``-style ``sets``).

    ``q``: where the stale Q comes from (``"dqn"``: the shipped or given ``checkpoint``; ``"stale-vi"``:
    value iteration on the stationary tabular model; None: no stale Q, so α must be 0, plain MCTS).
    ``preset``: ``"best"`` (the environment's best measured search: Bellman backups with graph reuse
    on a tabular model) or ``"paper"`` (UCT with averaged rollout returns); ``backup`` / ``reuse`` /
    ``gamma`` / ``leaf`` override it. ``config``: search settings other than the environment's defaults.
    ``max_steps``: the run's step limit, which the search plans for (None: the model's own). ``alpha``: the
    mix (None: the preset's ``alpha``, 0 on a tabular model, else 0.5). The search is warmed up.
    """
    from agent.policies.stale import stale_q

    spec = get_env(env)
    if params is None:
        params = spec.make_params(sets)
    if alpha is None:
        fixed = spec.preset(preset).alpha
        alpha = 0.5 if fixed is None else fixed
    choice = choose_search(spec, preset, backup=backup, reuse=reuse, gamma=gamma, leaf=leaf)
    search = build_search(spec, params, choice, config, c=None if config is None else config.c, max_steps=max_steps)
    search.warm_up()
    q_fn = stale_q(env, q, checkpoint, params) if q is not None else None
    return Planner(search, q_fn, alpha, iteration_cap=choice.iteration_cap)


__all__ = ["SearchChoice", "build_search", "check_iteration_cap", "choose_search", "make_planner"]
