"""``pamcts evaluate``: play episodes in the world with a planner; episodes run in spawned workers.

Seeds: episode i of experiment seed S resets the world with a seed drawn from ``SeedSequence([S, i])``
and decision k of it searches with ``SeedSequence([S, i, k])``, so results do not depend on the
worker count (with an iteration budget; a wall-clock budget is not repeatable by nature).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.envs import get as get_env
from agent.envs import make_params
from agent.models import ParamError
from agent.models.base import check_max_steps
from agent.pamcts import ContinuousPAMCTS, Planner, check_alpha, takes_value
from agent.policies.stale import SOURCES as Q_SOURCES
from agent.policies.stale import optimal_q, stale_q, stale_rollout_policy
from agent.search.types import Budget
from agent.seeding import decision_seed, seed_words


def tabular_names() -> list[str]:
    """The registered environments with transition tables (for error messages)."""
    from agent.envs import specs

    return [s.name for s in specs() if s.tabular]


METHODS = ("mcts", "pamcts", "dqn", "alphazero", "optimal")
#: The methods of an environment with a box action: PA-MCTS, the search alone, the stale policy alone.
BOX_METHODS = ("pamcts", "mcts", "dqn")
BACKUPS = ("mean", "bellman")
ROLLOUTS = ("uniform", "paper", "stale-q")


@dataclass(frozen=True)
class EvalSpec:
    """Everything that defines an evaluation; picklable so spawned workers can rebuild the planner.

    Left at their defaults, the options mean what ``pamcts evaluate`` with no flag means: PA-MCTS with α
    swept on the evaluated setting first (``alpha=None``), the search and the sweep of the environment's
    ``preset`` (``"best"``; ``"paper"``: the paper's algorithm). ``backup``, ``reuse``, ``gamma``, ``leaf``
    and ``iteration_cap`` left None come from the preset; ``sweep`` holds :func:`agent.alpha.select_alpha`
    options given over the preset's (``grid``, ``iterations``, ``episodes``, ``horizon``, ``score``, …).
    """

    env: str
    sets: dict[str, str] = field(default_factory=dict)
    method: str = "pamcts"
    alpha: float | str | None = None  # pamcts: None, the preset's α (swept where it has none); "auto": swept
    iterations: int | None = None
    budget_ms: float | None = None
    episodes: int = 10
    seed: int = 0
    c: float | None = None
    share: str | None = None  # tabular transpositions: "none", "cell-step", "cell" (default: per env)
    max_steps: int | None = None  # the run's step limit: world, search horizon, sweep and optimum (None: the env's)
    q_source: str = "dqn"  # the stale Q: the shipped DDQN, or value iteration on the stationary model
    checkpoint: str | None = None  # a DDQN / AlphaZero checkpoint other than the shipped one
    rollout: str = "uniform"  # "uniform", "paper" (the paper's code's per-cell rollout policy) or "stale-q" (tabular)
    max_depth: int | None = None  # search depth cap, tree + rollout (default: the config's 500)
    world_sets: dict[str, str] | None = None  # the world's true params when the model's (``sets``) differ
    backup: str | None = None  # "mean": the paper's averaged rollout returns; "bellman": Bellman backups (tabular)
    gamma: float | None = None  # the search's discount (1 = the undiscounted return)
    reuse: bool | None = None  # bellman backups: keep the search graph between the decisions of one episode
    iteration_cap: int | None = None  # with budget_ms alone: a decision also stops after this many iterations
    preset: str = "best"  # where the options left None come from (agent.envs.PRESETS)
    leaf: str | None = None  # bellman backups: the leaf estimate (agent.search.dp.LEAVES)
    sweep: dict[str, Any] = field(default_factory=dict)  # select_alpha options over the preset's
    # the world's changes in the middle of each episode: (step, --set strings), the world's params from that
    # step on; the agent plans on them (and sweeps α for them, as the daemon does) ``tell_after`` steps later
    changes: tuple[tuple[int, dict[str, str]], ...] = ()
    tell_after: int = 0
    # or params that drift every step: ``KEY=RATE[@N]`` / ``KEY=walk:SD[@N]`` rules, as ``pamcts simulator --drift``
    drift: tuple[str, ...] = ()

    def choice(self) -> Any:
        """The search options in force: those given, the rest from the environment's preset."""
        from agent.planner import choose_search

        mean_only = self.rollout != "uniform" or self.share is not None
        # the preset's cap is PA-MCTS's; another method searches until its budget ends unless told otherwise
        cap = self.iteration_cap if self.iteration_cap is not None or self.method == "pamcts" else 0
        return choose_search(get_env(self.env), self.preset, backup=self.backup, reuse=self.reuse, gamma=self.gamma,
                             iteration_cap=cap, leaf=self.leaf, mean_only=mean_only)

    def validate(self) -> None:
        make_params(self.env, self.sets)
        if self.world_sets is not None:
            make_params(self.env, self.world_sets)
        if self.method not in METHODS:
            raise ParamError("method", f"{self.method!r}; accepted: {', '.join(METHODS)}")
        if get_env(self.env).box is not None:
            self._validate_box()
        if self.alpha == "auto":
            if self.method != "pamcts":
                raise ParamError("alpha", "'auto' needs --method pamcts")
        elif self.alpha is not None:
            check_alpha(self.alpha)
        choice = self.choice()  # ParamError naming a preset, backup or leaf it cannot take
        if self.q_source not in Q_SOURCES:
            raise ParamError("q", f"{self.q_source!r}; accepted: {', '.join(Q_SOURCES)}")
        tabular = get_env(self.env).tabular
        if self.q_source == "stale-vi" and not tabular:
            raise ParamError("q", f"stale-vi needs a tabular environment ({', '.join(tabular_names())})")
        if self.rollout not in ROLLOUTS:
            raise ParamError("rollout", f"{self.rollout!r}; accepted: {', '.join(ROLLOUTS)}")
        if self.rollout != "uniform" and not tabular:
            raise ParamError("rollout", f"{self.rollout} rollouts need a tabular environment "
                                        f"({', '.join(tabular_names())})")
        if choice.backup not in BACKUPS:
            raise ParamError("backup", f"{choice.backup!r}; accepted: {', '.join(BACKUPS)}")
        if choice.backup == "bellman":
            if not tabular:
                raise ParamError("backup", "bellman backups need a tabular environment "
                                           f"({', '.join(tabular_names())}), not {self.env}")
            if self.share is not None:
                raise ParamError("share", "--share applies to --backup mean; bellman backups always key nodes "
                                          "by (cell, step)")
            if self.rollout != "uniform":
                raise ParamError("rollout", f"--rollout {self.rollout} applies to --backup mean; bellman backups start "
                                            "leaves from the determinization bound, not rollouts")
        if choice.reuse and choice.backup != "bellman":
            raise ParamError("reuse", "--reuse applies to --backup bellman (the graph of (cell, step) nodes)")
        if self.method == "optimal" and not tabular:
            raise ParamError("method", f"optimal needs a tabular environment ({', '.join(tabular_names())}), "
                                       f"not {self.env}")
        if self.max_steps is not None:
            check_max_steps(self.max_steps)
        if self.episodes < 1:
            raise ParamError("episodes", f"{self.episodes!r} is outside the accepted range [1, inf)")
        self._validate_changes()
        self.budget()

    def _validate_box(self) -> None:
        """ParamError naming an option a box action's search does not take (its options are the spec's ``box``)."""
        if self.method not in BOX_METHODS:
            raise ParamError("method", f"{self.method!r}: {self.env} has a box action; accepted: "
                                       f"{', '.join(BOX_METHODS)} (dqn: its stale policy alone)")
        given = [k for k in ("c", "share", "max_depth", "backup", "gamma", "reuse", "leaf", "iteration_cap")
                 if getattr(self, k) is not None]
        if self.rollout != "uniform":
            given.append("rollout")
        if given:
            raise ParamError(given[0], f"applies to a search over discrete actions; {self.env} has a box action")

    def _validate_changes(self) -> None:
        """ParamError naming ``change_at`` (steps ≥ 1, increasing), a change's key, or ``tell_after``."""
        spec, last = get_env(self.env), 0
        for step, sets in self.changes:
            if isinstance(step, bool) or not isinstance(step, int) or step <= last:
                raise ParamError("change_at", f"{step!r}: change steps must be integers ≥ 1, increasing")
            if not sets:
                raise ParamError("change", f"the change at step {step} sets nothing (give --change KEY=VALUE)")
            spec.check_change(sets)  # a fixed key (a map) or an unknown one, named
            last = step
        if isinstance(self.tell_after, bool) or not isinstance(self.tell_after, int) or self.tell_after < 0:
            raise ParamError("tell_after", f"{self.tell_after!r} is outside the accepted range [0, inf)")
        if self.drift:
            from agent.worlds.drift import parse_drift

            parse_drift(spec, self.drift)  # ParamError naming drift.KEY
            if self.changes:
                raise ParamError("drift", "give either drifting params (--drift) or changes (--change-at), not both")
            if self.method not in ("pamcts", "mcts", "dqn") or self.rollout != "uniform" or self.world_sets:
                raise ParamError("drift", "drifting params are played by pamcts, mcts or dqn with uniform rollouts, "
                                          "the world's params those of --set")

    def phases(self) -> list[EvalSpec]:
        """The spec of each stretch of an episode between changes (its params in force, no changes): the
        first is the episode's start, then one per change."""
        first = replace(self, changes=(), tell_after=0)
        out, sets, world = [first], dict(self.sets), dict(self.world_sets or self.sets)
        for _, change in self.changes:
            sets, world = get_env(self.env).merge_sets(sets, change), get_env(self.env).merge_sets(world, change)
            out.append(replace(first, sets=sets, world_sets=world if self.world_sets is not None else None))
        return out

    def budget(self) -> Budget:
        if self.method in ("optimal", "dqn") and self.iterations is None and self.budget_ms is None:
            return Budget(iterations=0)  # no search runs
        if (self.iterations is None) == (self.budget_ms is None):
            raise ParamError("budget", "give exactly one of --iterations N or --budget-ms MS")
        return Budget(iterations=self.iterations, ms=self.budget_ms)

    @property
    def effective_alpha(self) -> float:
        """The α the planner mixes with (a PA-MCTS spec must have its α: :func:`with_swept_alpha`)."""
        alpha = {"mcts": 0.0, "alphazero": 0.0, "optimal": 1.0, "dqn": 1.0}.get(self.method, self.alpha)
        if alpha is None or alpha == "auto":
            raise ParamError("alpha", "PA-MCTS needs α in [0, 1], or the sweep (with_swept_alpha) to choose it")
        return alpha


def sweep_alpha(spec: EvalSpec) -> Any:
    """The α sweep of ``spec``'s setting: the up-to-date model searched as the evaluated planner will (its
    backup, leaf, rollout, c, share, γ and step limit), afresh at every decision; the options not in
    ``spec.sweep`` from the preset (:meth:`agent.alpha.SweepConfig.for_preset`). Returns a SweepResult."""
    from agent.alpha import SweepConfig, select_alpha

    config = SweepConfig.for_preset(get_env(spec.env).preset(spec.preset), **spec.sweep)  # ParamError: a bad option
    probe = replace(spec, method="mcts", alpha=None, iterations=1, budget_ms=None, episodes=1)
    search = build_planner(probe).search  # warmed up
    q = stale_q(spec.env, spec.q_source, spec.checkpoint, search.model.params)
    return select_alpha(search, q, config, seed=spec.seed)


def with_swept_alpha(spec: EvalSpec) -> tuple[EvalSpec, Any]:
    """``spec`` with its α: as given; with ``alpha=None`` the preset's (``Preset.alpha``), or where it has
    none or a sweep option is given, as with ``"auto"``, the one :func:`sweep_alpha` chooses; and the sweep's
    result (None when none ran)."""
    if spec.method != "pamcts" or spec.alpha not in (None, "auto"):
        return spec, None
    fixed = get_env(spec.env).preset(spec.preset).alpha
    asked = any(v is not None for v in spec.sweep.values())  # a sweep option given asks for the sweep
    if spec.alpha is None and fixed is not None and not asked:
        return replace(spec, alpha=fixed), None
    res = sweep_alpha(spec)
    return replace(spec, alpha=res.alpha), res


class DriftPlanner:
    """The agent of a world whose params drift: the online agent (:class:`agent.online.OnlineAgent`, as the
    daemon's) told each new params value, its search re-bound to their model; α stays the run's."""

    def __init__(self, spec: EvalSpec) -> None:
        from agent.online import OnlineAgent

        alpha = spec.effective_alpha
        overrides = {k: v for k, v in (("share", spec.share), ("max_depth", spec.max_depth)) if v is not None}
        config = replace(get_env(spec.env).search_config, **overrides) if overrides else None
        self.start = make_params(spec.env, spec.sets)
        leaf_q = spec.method == "pamcts" and (config or get_env(spec.env).search_config).leaf == "bootstrap"
        self.online = OnlineAgent(get_env(spec.env), spec.choice(), params=self.start, fixed_alpha=alpha,
                                  seed=spec.seed, q_source=spec.q_source if alpha > 0 or leaf_q else None,
                                  checkpoint=spec.checkpoint, max_steps=spec.max_steps, search_config=config,
                                  c=spec.c, q_at_alpha_zero=False)

    @property
    def search(self) -> Any:
        return self.online.planner.search

    def tell(self, params: Any) -> None:
        """Plan on ``params`` from the next decision on."""
        self.online.set_params(params)

    def decide(self, state: Any, t: int, budget: Budget, seed: int) -> Any:
        return self.online.planner.decide(state, t, budget, seed)


class BoxPlanner:
    """The planner of an environment with a box action (:class:`agent.pamcts.ContinuousPAMCTS` on the
    spec's search at ``spec``'s params, its stale policy from the spec or ``checkpoint``); ``tell(params)``: plan on
    ``params`` from the next decision on (a drift)."""

    def __init__(self, spec: EvalSpec) -> None:
        env = get_env(spec.env)
        params = make_params(spec.env, spec.sets)
        self.env, self.max_steps = env, spec.max_steps
        search = env.search_on(env.make_model(params, spec.max_steps))
        self.pamcts = ContinuousPAMCTS(search, stale_q(spec.env, spec.q_source, spec.checkpoint, params),
                                       spec.effective_alpha)
        self.search = search

    def tell(self, params: Any) -> None:
        self.search.rebind(self.env.make_model(params, self.max_steps))

    def decide(self, state: Any, t: int, budget: Budget, seed: int) -> Any:
        return self.pamcts.decide(state, t, budget, seed)


def build_planner(spec: EvalSpec) -> Planner:
    """The planner of ``spec``: the search on the evaluated params, and the stale Q for PA-MCTS (a
    :class:`DriftPlanner` where the params drift; a :class:`BoxPlanner` for a box action)."""
    if get_env(spec.env).box is not None:
        return BoxPlanner(spec)
    if spec.drift:
        return DriftPlanner(spec)
    params = make_params(spec.env, spec.sets)
    choice = spec.choice()
    cfg = get_env(spec.env).search_config
    overrides = {k: v for k, v in (("share", spec.share), ("max_depth", spec.max_depth)) if v is not None}
    if overrides:
        cfg = replace(cfg, **overrides)
    if spec.rollout in ("stale-q", "paper"):  # rollouts that follow a per-cell policy table
        from agent.policies.paper_rollouts import paper_rollout_policy
        from agent.search.uct import UCTSearch

        given = {k: v for k, v in (("c", spec.c), ("gamma", spec.gamma)) if v is not None}
        cfg = replace(cfg, rollout="table", **given)
        table = (paper_rollout_policy(spec.env, params) if spec.rollout == "paper"  # the paper's code's
                 else stale_rollout_policy(spec.env, spec.q_source, spec.checkpoint, params=params))
        search = UCTSearch(get_env(spec.env).make_model(params, spec.max_steps), cfg, rollout_policy=table)
    else:  # the spec's search (averaged returns) or Bellman backups over the known tables
        from agent.planner import build_search

        search = build_search(get_env(spec.env), params, choice, cfg, c=spec.c, max_steps=spec.max_steps)
    alpha = spec.effective_alpha
    if spec.method == "optimal":  # greedy on the exact Q of the true params: no search runs
        q_fn = optimal_q(spec.env, params, spec.max_steps)
    elif spec.method == "alphazero":  # the shipped network's priors and values, the up-to-date model
        from agent.policies.alphazero import load_planner

        return load_planner(spec.env, params, spec.checkpoint)
    else:
        wants = alpha > 0 or (spec.method == "pamcts" and takes_value(search))
        q_fn = stale_q(spec.env, spec.q_source, spec.checkpoint, params) if wants else None
    search.warm_up()
    return Planner(search, q_fn, alpha, iteration_cap=choice.iteration_cap)


def run_episode(spec: EvalSpec, planners: Planner | list[Planner], index: int) -> dict:
    """Play episode ``index`` of ``spec`` in the world; returns its return and decision timings. With changes,
    ``planners`` holds one planner per phase (:meth:`EvalSpec.phases`): the world takes phase k's params at
    its change step, the agent plans with phase k's planner ``tell_after`` steps later, and the return is
    also split by the world's phase (``phase_returns``)."""
    planners = planners if isinstance(planners, list) else [planners]
    phases = spec.phases() if spec.changes else [spec]
    world_params = [make_params(spec.env, p.world_sets or p.sets) for p in phases]
    world = get_env(spec.env).make_world(world_params[0], spec.max_steps)
    world.reset(seed_words(spec.seed, index))
    for p in planners:  # a planner taken up mid-episode must not go on with an earlier episode's graph
        getattr(p.search, "new_episode", lambda: None)()
    budget = spec.budget()
    limit = planners[0].search.model.max_steps if spec.max_steps is None else spec.max_steps
    steps = [step for step, _ in spec.changes]
    k_world = k_agent = 0
    total, by_phase, ms, iters, misses, model_steps = 0.0, [0.0] * len(phases), [], 0, 0, 0
    drift = _Drift(spec, world_params[0], index, planners[0]) if spec.drift else None
    while True:
        if drift is not None:
            drift.step(world)
        while k_world < len(steps) and world.t >= steps[k_world]:
            k_world += 1
            world.set_params(world_params[k_world])
        while k_agent < len(steps) and world.t >= steps[k_agent] + spec.tell_after:
            k_agent += 1
        d = planners[k_agent].decide(world.model_state(), world.t, budget, decision_seed(spec.seed, index, world.t))
        ms.append(d.decision_ms)
        iters += d.iterations
        model_steps += d.model_steps
        misses += not d.deadline_met
        _, r, term, trunc = world.step(d.action)
        total += r
        by_phase[k_world] += r
        if term or trunc or world.t >= limit:
            break
    out = {"episode": index, "return": total, "steps": world.t, "decision_ms": ms, "iterations": iters,
           "deadline_misses": misses, "model_steps": model_steps}
    if spec.changes:
        out["phase_returns"] = by_phase
    return out


class _Drift:
    """One episode's drifting params: moved at the start of each step (as the simulator's ``--drift``), put into
    the world, and told to the agent ``tell_after`` steps later."""

    def __init__(self, spec: EvalSpec, start: Any, index: int, planner: DriftPlanner) -> None:
        from collections import deque

        from agent.worlds.drift import DriftSchedule, parse_drift

        self.env, self.spec, self.planner = get_env(spec.env), spec, planner
        self.schedule = DriftSchedule(self.env, parse_drift(self.env, spec.drift), seed=spec.seed)
        self.schedule.start_episode(start, index)
        self.sets = dict(spec.sets)
        self.pending: deque[tuple[int, Any]] = deque()
        planner.tell(start)

    def step(self, world: Any) -> None:
        moved = self.schedule.step(world.t)
        if moved:
            self.sets = self.env.merge_sets(self.sets, moved)
            params = self.env.make_params(self.sets)
            world.set_params(params)
            self.pending.append((world.t, params))
        while self.pending and world.t >= self.pending[0][0] + self.spec.tell_after:
            self.planner.tell(self.pending.popleft()[1])


_WORKER: dict[str, Any] = {}


def _init_worker(spec: EvalSpec, phases: list[EvalSpec]) -> None:
    import logging

    logging.getLogger("pamcts.stale").setLevel(logging.ERROR)  # the parent has said where the stale Q comes from
    _WORKER["spec"] = spec
    _WORKER["planners"] = [build_planner(p) for p in phases]


def _worker_episode(index: int) -> dict:
    return run_episode(_WORKER["spec"], _WORKER["planners"], index)


def _episode_range(task: tuple[EvalSpec, list[EvalSpec], int, int]) -> list[dict]:
    """Episodes ``lo`` to ``hi`` of a spec, with planners of their own (one task of a Ray backend)."""
    spec, phases, lo, hi = task
    planners = [build_planner(p) for p in phases]
    return [run_episode(spec, planners, i) for i in range(lo, hi)]


def evaluate(spec: EvalSpec, workers: int | None = None, progress: bool = True, backend: str = "local",
             address: str | None = None) -> dict:
    """Run ``spec.episodes`` episodes (in ``workers`` spawned processes, or ``backend="ray"``: as Ray tasks of
    a local cluster or the one at ``address``) and summarise them; a PA-MCTS spec without α has it swept first
    (the result's ``alpha_selection``). Episodes are seeded by their index: every backend gives the same numbers."""
    spec.validate()
    swept = [with_swept_alpha(p) for p in spec.phases()]  # α for each phase's params, as the daemon sweeps
    phases = [p for p, _ in swept]
    sweep = swept[0][1]
    spec = replace(phases[0], changes=spec.changes, tell_after=spec.tell_after)
    workers = max(1, min(workers or os.cpu_count() or 1, spec.episodes))
    start = time.perf_counter()
    results: list[dict] = []
    planners = [build_planner(p) for p in phases]  # here first: a bad checkpoint is one clear error, not one per worker
    bar = _progress(progress, spec.episodes)
    if backend != "local":
        from agent.experiments.backends import make_backend

        be = make_backend(backend, workers, address)
        cuts = np.linspace(0, spec.episodes, workers + 1).astype(int)
        try:
            for _, chunk in be.map_unordered(_episode_range, [(spec, phases, int(a), int(b)) for a, b in
                                                              zip(cuts[:-1], cuts[1:], strict=True) if b > a]):
                for res in chunk:
                    results.append(res)
                    bar.advance(res)
        finally:
            be.close()
        results.sort(key=lambda r: r["episode"])
    elif workers == 1:
        for i in range(spec.episodes):
            results.append(run_episode(spec, planners, i))
            bar.advance(results[-1])
    else:
        ctx = mp.get_context("spawn")  # never fork: forking after a Zenoh session deadlocks
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(spec, phases)) as ex:
            for res in ex.map(_worker_episode, range(spec.episodes)):
                results.append(res)
                bar.advance(res)
    bar.close()
    returns = np.array([r["return"] for r in results])
    ms = np.concatenate([np.asarray(r["decision_ms"]) for r in results])
    params = make_params(spec.env, spec.world_sets or spec.sets)
    extra = _by_phase(spec, swept, results) if spec.changes else {}
    if spec.drift:
        extra = {"drift": list(spec.drift), "tell_after": spec.tell_after}
    if get_env(spec.env).tabular and not (spec.changes or spec.drift):  # the ceiling every method is measured against
        q = optimal_q(spec.env, params, spec.max_steps)
        extra["optimal_value"] = q.value(q.model.initial(None))
        extra["max_steps"] = int(q.model.max_steps)
    return {
        "env": spec.env,
        "params": params.to_dict(),
        "method": spec.method,
        "alpha": spec.effective_alpha,
        "iterations": spec.iterations,
        "budget_ms": spec.budget_ms,
        "episodes": spec.episodes,
        "seed": spec.seed,
        "mean_return": float(returns.mean()),
        "stderr": float(returns.std(ddof=1) / math.sqrt(len(returns))) if len(returns) > 1 else 0.0,
        "returns": returns.tolist(),
        "decisions": int(ms.size),
        "mean_decision_ms": float(ms.mean()),
        "p99_decision_ms": float(np.percentile(ms, 99)),
        "max_decision_ms": float(ms.max()),
        "deadline_misses": int(sum(r["deadline_misses"] for r in results)),
        "mean_iterations": float(sum(r["iterations"] for r in results) / ms.size),
        # the search's model steps a second of decision time (0 where no search ran)
        "model_steps_per_s": float(sum(r["model_steps"] for r in results) / max(ms.sum() / 1e3, 1e-12)),
        "workers": workers,
        "wall_s": time.perf_counter() - start,
        **extra,
        **({} if sweep is None else {"alpha_selection": sweep.to_dict(), "alpha_selection_s": sweep.wall_s}),
    }


def _by_phase(spec: EvalSpec, swept: list[tuple[EvalSpec, Any]], results: list[dict]) -> dict:
    """The return of each phase (the world's params in force from its step on): mean ± s.e. over the episodes
    (one that ended before the phase adds 0), the episodes that reached it, and the α the agent used in it."""
    by = np.array([r["phase_returns"] for r in results])
    n = len(results)
    rows = []
    for k, (p, sw) in enumerate(swept):
        start = 0 if k == 0 else spec.changes[k - 1][0]
        row = {"from_step": start, "params": make_params(spec.env, p.sets).to_dict(), "alpha": p.effective_alpha,
               "mean_return": float(by[:, k].mean()),
               "stderr": float(by[:, k].std(ddof=1) / math.sqrt(n)) if n > 1 else 0.0,
               "episodes_reaching": int(sum(r["steps"] > start for r in results))}
        if sw is not None:
            row["alpha_selection"] = sw.to_dict()
        rows.append(row)
    return {"tell_after": spec.tell_after, "phases": rows}


class _progress:
    """A rich progress bar on stderr (or nothing)."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.p = None
        self.sum = 0.0
        self.n = 0
        if enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.p = Progress(TextColumn("episodes"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                              TextColumn("{task.fields[info]}"), console=Console(file=sys.stderr),
                              transient=False)
            self.task = self.p.add_task("eval", total=total, info="")
            self.p.start()

    def advance(self, res: dict) -> None:
        self.sum += res["return"]
        self.n += 1
        if self.p is not None:
            self.p.update(self.task, advance=1, info=f"mean return {self.sum / self.n:.3f}")

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()
