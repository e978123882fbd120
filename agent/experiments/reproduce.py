"""``pamcts reproduce``: the paper's Table 1, figures, runtime table and noisy-model experiment.

    pamcts reproduce --out results/ [--quick] [--only ENV ...] [--workers W] [--backend local|ray] [--address A]

The work is a list of *cells*, each an :class:`~agent.experiments.evaluate.EvalSpec` (or an α sweep,
or a DDQN fine-tuning run) split into chunks of episodes. A finished chunk is written at once to
``OUT/cells/<id>.json``, so an interrupted run resumes where it stopped (finished chunks are
skipped; the id is a hash of what defines the chunk, so a changed grid never reuses stale numbers).
Cells run in three phases: α sweeps; evaluations (PA-MCTS cells with ``alpha="auto"`` take the α
their sweep chose); then the DDQN fine-tuning runs, whose target is the PA-MCTS return just measured.

Seeds: every evaluation uses ``pamcts evaluate``'s scheme (episode i: ``SeedSequence([seed, i])``),
so the methods of one setting meet the same episodes, and with an iteration budget the numbers do
not depend on the worker count or the backend (local pool or Ray). Wall-clock cells are not
repeatable by nature.

Outputs under OUT: ``episodes.csv`` (one row per episode of every cell), ``sweeps.csv`` (score per α
of every sweep), ``table1.md`` (Table 1's shape, ours beside the paper's, optimum for the tabular
envs), ``runtime.md``, ``noisy.md``, ``summary.json`` and ``figures/*.png``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import multiprocessing as mp
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.alpha import DEFAULT_MAX_EPISODES, DEFAULT_TOLERANCE
from agent.experiments.evaluate import TABULAR, EvalSpec, build_planner, optimal_q, run_episode, stale_q
from agent.models import ENVS, ParamError, make_params

# ---------------------------------------------------------------------------------------------
# The paper's Table 1 (DDQN, MCTS, AlphaZero, PA-MCTS), keyed by our setting labels.

PAPER: dict[str, dict[str, tuple[str, str, str, str]]] = {
    "cartpole": {
        "g=9.8": ("2500.0 ± 0.0", "846.456 ± 43.228", "2403.261 ± 35.946", "2500.0 ± 0.0"),
        "g=20": ("2500.0 ± 0.0", "918.022 ± 46.554", "2278.90 ± 52.9", "2500.0 ± 0.0"),
        "g=50": ("22.061 ± 0.729", "778.511 ± 44.90", "1920.261 ± 78.547", "2500.0 ± 0.0"),
        "g=500": ("7.083 ± 0.126", "111.578 ± 17.705", "626.178 ± 80.091", "954.656 ± 90.150"),
        "m=1.0": ("500.0 ± 0.0", "892.956 ± 42.674", "1340.006 ± 86.713", "2500.0 ± 0.0"),
        "m=1.2": ("1249.661 ± 90.587", "802.905 ± 30.748", "2093.411 ± 65.519", "1715.783 ± 68.101"),
        "m=1.3": ("475.35 ± 67.96", "904.078 ± 38.404", "1346.433 ± 86.238", "904.078 ± 38.404"),
        "m=1.5": ("2.0 ± 0.0", "2.0 ± 0.0", "2.0 ± 0.0", "2.0 ± 0.0"),
    },
    "frozenlake": {
        "p=1": ("1.0 ± 0.0", "1.0 ± 0.0", "1.0 ± 0.0", "1.0 ± 0.0"),
        "p=5/6": ("0.830 ± 0.012", "0.806 ± 0.012", "0.809 ± 0.013", "0.830 ± 0.012"),
        "p=19/30": ("0.522 ± 0.016", "0.56 ± 0.017", "0.523 ± 0.017", "0.587 ± 0.016"),
        "p=13/30": ("0.26 ± 0.014", "0.764 ± 0.013", "0.235 ± 0.014", "0.796 ± 0.013"),
        "p=1/3": ("0.12 ± 0.01", "0.866 ± 0.01", "0.114 ± 0.011", "0.936 ± 0.009"),
    },
    "cliffwalking": {
        "p=0": ("0.88 ± 0.00", "0.869 ± 0.001", "0.874 ± 0.00", "0.88 ± 0.00"),
        "p=0.1": ("0.291 ± 0.016", "0.7 ± 0.011", "0.27 ± 0.014", "0.7 ± 0.011"),
        "p=0.2": ("0.102 ± 0.011", "0.459 ± 0.015", "0.081 ± 0.009", "0.459 ± 0.015"),
        "p=0.3": ("0.034 ± 0.006", "0.173 ± 0.012", "0.012 ± 0.004", "0.173 ± 0.012"),
    },
    "lunarlander": {
        "wind=0": ("256.034 ± 2.939", "-76.867 ± 3.792", "-286.325 ± 16.759", "256.034 ± 2.939"),
        "wind=10": ("241.676 ± 4.956", "-79.745 ± 4.697", "-250.502 ± 14.967", "241.676 ± 4.955"),
        "wind=15": ("192.877 ± 9.25", "-94.906 ± 6.440", "-255.377 ± 13.234", "192.877 ± 9.25"),
        "wind=20": ("113.431 ± 14.113", "-119.177 ± 8.654", "-253.276 ± 11.086", "113.43 ± 14.113"),
    },
}

#: Setting label -> ``--set`` overrides.
SETTINGS: dict[str, dict[str, dict[str, str]]] = {
    "cartpole": {
        **{f"g={g}": {"gravity": g} for g in ("9.8", "20", "50", "500")},
        **{f"m={m}": {"masspole": m} for m in ("1.0", "1.2", "1.3", "1.5")},
    },
    "frozenlake": {f"p={p}": {"p": p} for p in ("1", "5/6", "19/30", "13/30", "1/3")},
    "cliffwalking": {f"p={p}": {"p": p} for p in ("0", "0.1", "0.2", "0.3")},
    "lunarlander": {f"wind={w}": {"wind_power": w} for w in ("0", "10", "15", "20")},
}


@dataclass(frozen=True)
class SweepOpts:
    """α-selection settings of one environment (see :func:`agent.alpha.select_alpha`)."""

    grid: tuple[float, ...] = tuple(round(0.05 * i, 2) for i in range(21))
    iterations: int = 25
    episodes: int = 8
    horizon: int = 200
    racing: float | None = None  # beyond the paper: prune by paired z-tests instead of halving
    max_episodes: int = DEFAULT_MAX_EPISODES  # with racing: episodes per α at most
    score: str = "episodes"  # beyond the paper: "tables" scores α exactly on the tabular model's tables
    searches: int | None = None  # with score "tables": searches per reachable cell (None: adaptive rounds)
    tolerance: float = DEFAULT_TOLERANCE  # with score "tables" and adaptive rounds: when to stop (agent.alpha)


#: UCB1 c of the search with the paper's rollout policies (``--rollout paper``), tuned on held-out
#: episodes (``--seed 7``) over c ∈ {1, 3, 10, 30}; see the README.
PAPER_ROLLOUT_C = {"frozenlake": 3.0, "cliffwalking": 30.0}
#: ... and its discount: the paper's code backs up the undiscounted return; on the held-out episodes
#: γ = 1 was better on FrozenLake and not on the Cliff (None: the default 0.99).
PAPER_ROLLOUT_GAMMA: dict[str, float | None] = {"frozenlake": 1.0, "cliffwalking": None}
#: z of the racing sweep of the selection-quality table: α is dropped when it is more than 2 paired
#: standard errors below the leader.
RACING_Z = 2.0
PAPER_ROLLOUT_SWEEP_EPISODES = 32  # episodes per round of that column's α sweep (at the evaluated budget)


@dataclass(frozen=True)
class EnvGrid:
    """What is run for one environment.

    ``table_iterations``: the paper's fixed budget (the largest count of its appendix figures);
    ``az_iterations``: AlphaZero's; ``wall_ms``: the equal wall-clock column; ``fig_iterations`` x
    ``fig_alphas``: the reward-vs-iterations figure and the α heat-map (``fig_episodes`` each);
    ``extra_iterations``: PA-MCTS with α-selection at further counts (the 97 %-of-optimum check and
    the runtime table); ``baseline_episodes``: episodes of the MCTS / AlphaZero baselines when they
    are too slow for ``episodes`` (LunarLander).
    """

    episodes: int
    table_iterations: int
    az_iterations: int
    wall_ms: float
    fig_iterations: tuple[int, ...]
    fig_alphas: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75)
    fig_episodes: int | None = None
    extra_iterations: tuple[int, ...] = ()
    baseline_episodes: int | None = None
    az_episodes: int | None = None  # AlphaZero's episodes when its Python search is too slow for ``episodes``
    max_depth: int | None = None
    sweep: SweepOpts = SweepOpts()
    stale_q_rollouts: bool = False  # also PA-MCTS with rollouts ε-greedy on the stale Q (beyond the paper)
    bellman: bool = False  # also MCTS / PA-MCTS with Bellman backups, γ = 1 (beyond the paper)
    # Also MCTS / PA-MCTS with the hand-written rollout policy of the paper's code (tabular), at this c
    # (tuned on held-out episodes, see the README); None: not run.
    paper_rollout_c: float | None = None
    runtime_setting: str | None = None  # the changed setting of the runtime table / DDQN fine-tuning
    finetune_max_s: float = 600.0
    settings: tuple[str, ...] | None = None  # a subset of SETTINGS (None: all)


FULL: dict[str, EnvGrid] = {
    "cartpole": EnvGrid(episodes=30, table_iterations=300, az_iterations=100, az_episodes=10, wall_ms=1.0,
                        fig_iterations=(25, 100, 300), fig_alphas=(0.0, 0.5), fig_episodes=10,
                        extra_iterations=(25, 100), sweep=SweepOpts(episodes=4, horizon=200), runtime_setting="g=50",
                        finetune_max_s=300.0),
    "frozenlake": EnvGrid(episodes=100, table_iterations=3000, az_iterations=100, wall_ms=10.0,
                          fig_iterations=(25, 100, 500, 3000), fig_episodes=100, extra_iterations=(25, 100, 500),
                          stale_q_rollouts=True, bellman=True, runtime_setting="p=19/30",
                          sweep=SweepOpts(iterations=100), paper_rollout_c=PAPER_ROLLOUT_C["frozenlake"],
                          finetune_max_s=300.0),
    "cliffwalking": EnvGrid(episodes=100, table_iterations=1000, az_iterations=100, wall_ms=10.0,
                            fig_iterations=(25, 100, 1000), fig_episodes=100, extra_iterations=(25, 100),
                            stale_q_rollouts=True, bellman=True, runtime_setting="p=0.2",
                            sweep=SweepOpts(iterations=100), paper_rollout_c=PAPER_ROLLOUT_C["cliffwalking"],
                            finetune_max_s=300.0),
    "lunarlander": EnvGrid(episodes=30, table_iterations=20, az_iterations=20, wall_ms=20.0, fig_iterations=(),
                           baseline_episodes=5, max_depth=30,
                           sweep=SweepOpts(grid=(0.0, 0.5, 0.9, 1.0), iterations=5, episodes=4, horizon=1000)),
}

#: ``--quick``: a minutes-long subset with the same code paths (used by the tests).
QUICK: dict[str, EnvGrid] = {
    "cartpole": EnvGrid(episodes=2, table_iterations=10, az_iterations=5, wall_ms=0.5, fig_iterations=(5, 10),
                        fig_alphas=(0.0, 0.5), extra_iterations=(5,), max_depth=50,
                        sweep=SweepOpts(grid=(0.0, 0.5, 1.0), iterations=5, episodes=1, horizon=20),
                        runtime_setting="g=50", finetune_max_s=5.0, settings=("g=9.8", "g=50")),
    "frozenlake": EnvGrid(episodes=4, table_iterations=50, az_iterations=10, wall_ms=1.0, fig_iterations=(10, 50),
                          fig_alphas=(0.0, 0.5), extra_iterations=(10,), stale_q_rollouts=True, bellman=True,
                          paper_rollout_c=PAPER_ROLLOUT_C["frozenlake"],
                          sweep=SweepOpts(grid=(0.0, 0.5, 1.0), iterations=10, episodes=2, horizon=30),
                          runtime_setting="p=1/3", finetune_max_s=5.0, settings=("p=1", "p=1/3")),
    "cliffwalking": EnvGrid(episodes=3, table_iterations=20, az_iterations=10, wall_ms=1.0, fig_iterations=(20,),
                            fig_alphas=(0.0,), sweep=SweepOpts(grid=(0.0, 1.0), iterations=5, episodes=1, horizon=30),
                            settings=("p=0.1",)),
    "lunarlander": EnvGrid(episodes=1, table_iterations=2, az_iterations=2, wall_ms=2.0, fig_iterations=(),
                           max_depth=5, sweep=SweepOpts(grid=(0.5, 1.0), iterations=2, episodes=1, horizon=5),
                           settings=("wind=10",)),
}

NOISE_SIGMAS = (0.1, 1.0, 10.0)
_SPEC_DEFAULTS = {k: v for k, v in asdict(EvalSpec(env="cartpole")).items() if k != "env"}
_SWEEP_DEFAULTS = asdict(SweepOpts())
_SWEEP_BASE = ("grid", "iterations", "episodes", "horizon")  # always part of a sweep's identity


@dataclass(frozen=True)
class NoisyGrid:
    """The noisy-model experiment (CartPole): perceived gravity = true + N(0, σ), drawn per episode."""

    settings: tuple[str, ...] = ("g=50", "g=500")
    sigmas: tuple[float, ...] = NOISE_SIGMAS
    iterations: int = 100
    az_iterations: int = 50
    episodes: int = 10
    sweep: SweepOpts = SweepOpts(grid=tuple(round(0.1 * i, 1) for i in range(11)), episodes=4, horizon=100)


NOISY_FULL = NoisyGrid()
NOISY_QUICK = NoisyGrid(settings=("g=50",), sigmas=(1.0,), iterations=5, az_iterations=5, episodes=2,
                        sweep=SweepOpts(grid=(0.0, 1.0), iterations=5, episodes=1, horizon=10))

# ---------------------------------------------------------------------------------------------
# Cells and chunks


@dataclass(frozen=True)
class Cell:
    """One unit of the grid: ``kind`` "sweep" | "eval" | "noisy" | "finetune".

    ``spec`` defines an evaluation (its ``alpha`` is None for "auto": resolved from the sweep of the
    same setting); ``sweep`` the α-selection options; ``sigma`` the noise of a "noisy" cell;
    ``tags`` say which outputs use it (they are not part of its identity).
    """

    kind: str
    spec: EvalSpec
    auto: bool = False
    sweep: SweepOpts | None = None
    sigma: float = 0.0
    cap_s: float = 0.0  # "finetune": wall-clock cap of the run
    label: str = ""
    tags: frozenset[str] = field(default_factory=frozenset, compare=False)

    def ident(self) -> dict[str, Any]:
        # Only the spec's non-default fields: a new EvalSpec option leaves finished cells valid. The
        # episode count is not part of it either: a chunk is defined by its episode range, so more or
        # fewer episodes keep the chunks already run.
        spec = {k: v for k, v in asdict(self.spec).items()
                if k != "episodes" and v != _SPEC_DEFAULTS.get(k, object())}
        sweep = asdict(self.sweep) if self.sweep else None
        # The same for the sweep's later options (racing): at their defaults, not part of it; but an
        # adaptive tables sweep names its tolerance (its cells predate the rounds otherwise).
        if sweep is not None:
            sweep = {k: v for k, v in sweep.items() if k in _SWEEP_BASE or v != _SWEEP_DEFAULTS[k]
                     or (k == "tolerance" and sweep["score"] == "tables" and sweep["searches"] is None)}
        d = {"kind": self.kind, "spec": spec, "auto": self.auto, "sigma": self.sigma, "cap_s": self.cap_s,
             "sweep": sweep}
        return json.loads(json.dumps(d, sort_keys=True, default=str))

    @property
    def id(self) -> str:
        return hashlib.sha1(json.dumps(self.ident(), sort_keys=True).encode()).hexdigest()[:16]


def chunk_size(cell: Cell) -> int:
    """Episodes per task: small enough to spread one slow cell over the workers."""
    if cell.kind in ("sweep", "finetune"):
        return 1
    return 5 if cell.spec.env in ("cartpole", "lunarlander") else 25


def chunks(cell: Cell) -> list[tuple[int, int]]:
    n = 1 if cell.kind in ("sweep", "finetune") else cell.spec.episodes
    k = chunk_size(cell)
    return [(i, min(i + k, n)) for i in range(0, n, k)]


def build_cells(envs: Iterable[str], quick: bool, seed: int = 0) -> list[Cell]:
    """Every cell of the grid for ``envs`` (Table 1 both columns, figures, runtime, noisy)."""
    grids = QUICK if quick else FULL
    cells: dict[str, Cell] = {}

    def add(cell: Cell, *tags: str) -> None:
        # The same cell wanted by two outputs (e.g. Table 1 and a figure) runs once, with the larger
        # episode count (chunks are episode ranges, so the smaller count is a prefix of it).
        old = cells.get(cell.id)
        if old is not None and old.spec.episodes > cell.spec.episodes:
            cell = replace(cell, spec=old.spec)
        cells[cell.id] = replace(cell, tags=frozenset(tags) | (old.tags if old else frozenset()))

    for env in envs:
        g = grids[env]
        labels = g.settings or tuple(SETTINGS[env])
        for label in labels:
            sets = SETTINGS[env][label]
            base = EvalSpec(env=env, sets=sets, episodes=g.episodes, seed=seed, max_depth=g.max_depth)
            base_eps = g.baseline_episodes or g.episodes
            def ev(method: str, *tags: str, auto: bool = False, _base: EvalSpec = base, _g: EnvGrid = g,
                   _label: str = label, sweep: SweepOpts | None = None, **kw: Any) -> None:
                alpha = kw.pop("alpha", None)
                spec = replace(_base, method=method, alpha=alpha, **kw)
                opts = sweep or _g.sweep
                add(Cell("eval", spec, auto=auto, sweep=opts if auto else None, label=_label), *tags)
                if auto:  # its α sweep searches as the evaluation will (backup, rollout, γ, depth)
                    add(Cell("sweep", sweep_spec(spec), sweep=opts, label=_label), "sweep")

            ev("dqn", "table")
            ev("mcts", "table", iterations=g.table_iterations, episodes=base_eps)
            ev("alphazero", "table", iterations=g.az_iterations, episodes=g.az_episodes or base_eps)
            ev("pamcts", "table", auto=True, iterations=g.table_iterations)
            ev("mcts", "wall", budget_ms=g.wall_ms, episodes=base_eps)
            ev("pamcts", "wall", auto=True, budget_ms=g.wall_ms)
            if env in TABULAR:
                ev("optimal", "table")
                # Beyond the paper's low-iteration sweep: α swept at the evaluated budget itself.
                ev("pamcts", "matched", auto=True, iterations=g.table_iterations,
                   sweep=replace(g.sweep, iterations=g.table_iterations))
            if env in TABULAR and g.paper_rollout_c is not None:  # the paper's code's rollout policy
                pr = {"rollout": "paper", "c": g.paper_rollout_c, "gamma": PAPER_ROLLOUT_GAMMA.get(env)}
                ev("mcts", "paperroll", iterations=g.table_iterations, **pr)
                # Its α is swept at the evaluated budget with 32 episodes a round: at 100 iterations the
                # sweep prefers the middle α that mix the stale Q with a weak search (see the README).
                ev("pamcts", "paperroll", auto=True, iterations=g.table_iterations,
                   sweep=replace(g.sweep, iterations=g.table_iterations, episodes=PAPER_ROLLOUT_SWEEP_EPISODES), **pr)
            if g.bellman:  # beyond the paper: PA-MCTS at the table's budget with Bellman backups and graph reuse
                ev("pamcts", "bellmantable", auto=True, iterations=g.table_iterations, backup="bellman", gamma=1.0,
                   reuse=True)
            for it in g.extra_iterations:
                ev("pamcts", "extra", auto=True, iterations=it)
                if g.paper_rollout_c is not None:
                    ev("pamcts", "extra", auto=True, iterations=it, rollout="paper", c=g.paper_rollout_c,
                       gamma=PAPER_ROLLOUT_GAMMA.get(env))
                if g.stale_q_rollouts:
                    ev("pamcts", "extra", auto=True, iterations=it, rollout="stale-q")
                if g.bellman:  # beyond the paper: Bellman backups over the known tables, undiscounted
                    ev("pamcts", "extra", auto=True, iterations=it, backup="bellman", gamma=1.0)
                    ev("mcts", "extra", iterations=it, backup="bellman", gamma=1.0)
                    # and keeping the graph between the decisions of an episode (the same sweep: it never reuses)
                    ev("pamcts", "extra", auto=True, iterations=it, backup="bellman", gamma=1.0, reuse=True)
                    ev("mcts", "extra", iterations=it, backup="bellman", gamma=1.0, reuse=True)
            for it in g.fig_iterations:
                for a in g.fig_alphas:
                    kw = {"episodes": g.fig_episodes or g.episodes, "iterations": it}
                    if a == 0.0:
                        ev("mcts", "fig", **kw)
                    else:
                        ev("pamcts", "fig", alpha=a, **kw)
                ev("pamcts", "fig", auto=True, iterations=it, episodes=g.fig_episodes or g.episodes)
                if env in TABULAR:  # beyond the paper's low-iteration sweep: α swept at this budget itself,
                    # with the grid's episodes a round and with as many as the paper-rollout column's sweep
                    for tag, n in (("figmatched", g.sweep.episodes), ("figmatched32", PAPER_ROLLOUT_SWEEP_EPISODES)):
                        ev("pamcts", tag, auto=True, iterations=it, episodes=g.fig_episodes or g.episodes,
                           sweep=replace(g.sweep, iterations=it, episodes=n))
                # α swept at this budget and pruned by racing (paired z-tests) instead of halving
                ev("pamcts", "figraced", auto=True, iterations=it, episodes=g.fig_episodes or g.episodes,
                   sweep=replace(g.sweep, iterations=it, racing=RACING_Z))
                if env in TABULAR:  # α swept at this budget, scored exactly on the tables (no episodes)
                    ev("pamcts", "figtables", auto=True, iterations=it, episodes=g.fig_episodes or g.episodes,
                       sweep=replace(g.sweep, iterations=it, score="tables"))
            if g.fig_iterations:
                ev("dqn", "fig", episodes=g.fig_episodes or g.episodes)
            if label == g.runtime_setting:
                add(Cell("finetune", replace(base, method="dqn", episodes=1), cap_s=g.finetune_max_s, label=label),
                    "runtime")
    if "cartpole" in envs:
        ng = NOISY_QUICK if quick else NOISY_FULL
        for label in ng.settings:
            sets = SETTINGS["cartpole"][label]
            for sigma in ng.sigmas:
                base = EvalSpec(env="cartpole", sets=sets, episodes=ng.episodes, seed=seed,
                                max_depth=grids["cartpole"].max_depth)
                for method, kw in (("mcts", {"iterations": ng.iterations}), ("dqn", {}),
                                   ("alphazero", {"iterations": ng.az_iterations}),
                                   ("pamcts", {"iterations": ng.iterations})):
                    add(Cell("noisy", replace(base, method=method, **kw), auto=method == "pamcts",
                             sweep=ng.sweep if method == "pamcts" else None, sigma=sigma, label=label), "noisy")
    return list(cells.values())


# ---------------------------------------------------------------------------------------------
# Running one chunk (in a worker process or a Ray task)


def sweep_spec(spec: EvalSpec) -> EvalSpec:
    """The spec of the α sweep an auto-α evaluation needs: its setting and search options, nothing else."""
    keep = {k: getattr(spec, k) for k in ("env", "sets", "seed", "c", "share", "max_depth", "q_source", "checkpoint",
                                          "rollout", "backup", "gamma")}
    return EvalSpec(**keep, method="mcts", episodes=1, iterations=1)


def _sweep(spec: EvalSpec, opts: SweepOpts) -> dict[str, Any]:
    """The α sweep on ``spec``'s model, searching as its planner does."""
    from agent.alpha import select_alpha

    search = build_planner(sweep_spec(spec)).search  # warmed up
    res = select_alpha(search, stale_q(spec.env, spec.q_source, spec.checkpoint), grid=opts.grid,
                       iterations=opts.iterations, episodes=opts.episodes, horizon=opts.horizon, seed=spec.seed,
                       racing=opts.racing, max_episodes=opts.max_episodes, score=opts.score,
                       searches=opts.searches, tolerance=opts.tolerance)
    return res.to_dict()


def _episodes(spec: EvalSpec, lo: int, hi: int) -> list[dict[str, Any]]:
    planner = build_planner(spec)
    rows = []
    for i in range(lo, hi):
        t0 = time.perf_counter()
        r = run_episode(spec, planner, i)
        ms = np.asarray(r.pop("decision_ms"))
        rows.append({**r, "wall_s": time.perf_counter() - t0, "decisions": int(ms.size),
                     "mean_decision_ms": float(ms.mean()), "max_decision_ms": float(ms.max())})
    return rows


def _noisy_episodes(cell: Cell, lo: int, hi: int) -> list[dict[str, Any]]:
    """Episodes whose planner plans with a perceived gravity drawn per episode; the world keeps the truth."""
    from agent.estimation.noise import noisy_estimate

    spec = cell.spec
    true = make_params(spec.env, spec.sets)
    rows = []
    for i in range(lo, hi):
        rng = np.random.default_rng(np.random.SeedSequence([spec.seed, i, 7]))
        perceived = noisy_estimate(spec.env, true, {"gravity": cell.sigma}, rng)
        ep_spec = replace(spec, sets={**spec.sets, "gravity": repr(perceived.gravity)}, world_sets=spec.sets)
        sweep = None
        if cell.auto:
            sweep = _sweep(ep_spec, cell.sweep)
            ep_spec = replace(ep_spec, alpha=sweep["alpha"])
        row = _episodes(ep_spec, i, i + 1)[0]
        row["perceived_gravity"] = perceived.gravity
        if sweep is not None:
            row["alpha"] = sweep["alpha"]
            row["sweep_s"] = sweep["wall_s"]
        rows.append(row)
    return rows


def _finetune(cell: Cell, target: float) -> dict[str, Any]:
    """Fine-tune the shipped DDQN on the changed params until its greedy return reaches ``target``."""
    import torch

    from agent.policies import dqn
    from agent.policies.checkpoints import default_checkpoint, load_checkpoint

    spec = cell.spec
    params = make_params(spec.env, spec.sets)
    sd, meta = load_checkpoint(default_checkpoint(spec.env, "dqn"), env=spec.env, kind="dqn")
    base = dqn.default_config(spec.env)
    cap = cell.cap_s
    # Fine-tuning keeps exploring a little (the network already acts well) and checks often.
    # Tabular worlds are stochastic once changed: judge the greedy policy on 30 episodes, not 1.
    cfg = replace(base, steps=10 ** 7, eps_start=0.1, eps_end=0.02, eps_fraction=0.01,
                  learning_starts=min(base.learning_starts, 500), target_return=float(target),
                  eval_every=max(250, base.eval_every // 5),
                  eval_episodes=30 if spec.env in TABULAR else base.eval_episodes)
    torch.manual_seed(spec.seed)
    t0 = time.perf_counter()
    res = dqn.train(cfg, spec.seed, params=params, init={k: torch.as_tensor(v) for k, v in sd.items()},
                    max_wall_s=cap)
    wall = time.perf_counter() - t0
    best = res.meta["selection"]["best"]
    return {"target": float(target), "reached": bool(best and best["mean"] >= target), "wall_s": wall,
            "steps": res.meta["steps"], "best_eval": best, "cap_s": cap,
            "eval_episodes": cfg.eval_episodes}


def run_chunk(task: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk; ``task`` is plain data (``cell`` plus ``lo``/``hi`` and resolved inputs)."""
    cell: Cell = task["cell"]
    t0 = time.perf_counter()
    if cell.kind == "sweep":
        out: dict[str, Any] = {"sweep": _sweep(cell.spec, cell.sweep)}
    elif cell.kind == "finetune":
        out = {"finetune": _finetune(cell, task["target"])}
    elif cell.kind == "noisy":
        out = {"rows": _noisy_episodes(cell, task["lo"], task["hi"])}
    else:
        spec = cell.spec if not cell.auto else replace(cell.spec, alpha=task["alpha"])
        out = {"rows": _episodes(spec, task["lo"], task["hi"])}
        if cell.auto:
            out["alpha"] = task["alpha"]
    return {**out, "chunk_wall_s": time.perf_counter() - t0, "lo": task.get("lo", 0), "hi": task.get("hi", 1)}


# ---------------------------------------------------------------------------------------------
# Backends


class LocalBackend:
    """A pool of spawned worker processes (never fork: a Zenoh session or torch threads may exist)."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker)

    def map_unordered(self, fn: Callable, tasks: list[dict]) -> Iterable[tuple[dict, dict]]:
        futs = {self.ex.submit(fn, t): t for t in tasks}
        pending = set(futs)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                yield futs[f], f.result()

    def close(self) -> None:
        self.ex.shutdown(cancel_futures=True)


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)
    try:
        os.nice(5)
    except OSError:
        pass


class RayBackend:
    """The same chunks as Ray tasks: a local Ray cluster, or the one at ``address``."""

    def __init__(self, workers: int, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise ParamError("backend", "ray is not installed; pip install -e '.[ray]'") from None
        self.ray = ray
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
            if address:
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=workers, **kw)
        self._remote = ray.remote(num_cpus=1)(_ray_chunk)

    def map_unordered(self, fn: Callable, tasks: list[dict]) -> Iterable[tuple[dict, dict]]:
        refs = {self._remote.remote(t): t for t in tasks}
        pending = list(refs)
        while pending:
            done, pending = self.ray.wait(pending, num_returns=1)
            for r in done:
                yield refs[r], self.ray.get(r)

    def close(self) -> None:
        self.ray.shutdown()


def _ray_chunk(task: dict[str, Any]) -> dict[str, Any]:
    import torch

    torch.set_num_threads(1)
    return run_chunk(task)


# ---------------------------------------------------------------------------------------------
# Driver


@functools.cache
def _weights_sha(path: str) -> str:
    """The sha256 of a checkpoint's weights, as its sidecar records it (loading checks it matches)."""
    from agent.policies.checkpoints import checkpoint_paths

    return str(json.loads(checkpoint_paths(path)[1].read_text()).get("sha256", "?"))


def cell_nets(cell: Cell) -> dict[str, str]:
    """The networks a cell's numbers depend on, by weights sha256: a retrained checkpoint is a new
    definition even though the cell's spec is unchanged."""
    from agent.policies.checkpoints import default_checkpoint

    spec, nets = cell.spec, {}
    uses_q = spec.method in ("dqn", "pamcts") or spec.rollout == "stale-q" or cell.kind in ("sweep", "finetune")
    if uses_q and spec.q_source == "dqn":
        nets["dqn"] = _weights_sha(str(spec.checkpoint or default_checkpoint(spec.env, "dqn")))
    if spec.method == "alphazero":
        nets["alphazero"] = _weights_sha(str(spec.checkpoint or default_checkpoint(spec.env, "az")))
    return nets


@dataclass
class Store:
    """Finished chunks on disk: ``OUT/cells/<cell id>-<lo>.json``."""

    out: Path

    def path(self, cell: Cell, lo: int) -> Path:
        return self.out / "cells" / f"{cell.id}-{lo}.json"

    def get(self, cell: Cell, lo: int, hi: int, task: dict[str, Any] | None = None) -> dict | None:
        """The finished chunk, if it was run with this definition, these networks and these inputs
        (the α an auto-α cell took from its sweep, the target of a fine-tuning run)."""
        p = self.path(cell, lo)
        if not p.exists():
            return None
        d = json.loads(p.read_text())
        res = d["result"]
        ok = d.get("ident") == cell.ident() and res.get("hi") == hi and d.get("nets") == cell_nets(cell)
        if ok and task is not None and "alpha" in task:
            ok = res.get("alpha") == task["alpha"]
        if ok and task is not None and "target" in task:
            ok = res.get("finetune", {}).get("target") == task["target"]
        return res if ok else None

    def put(self, cell: Cell, lo: int, result: dict) -> None:
        p = self.path(cell, lo)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(".tmp")
        tmp.write_text(json.dumps({"ident": cell.ident(), "nets": cell_nets(cell), "label": cell.label,
                                   "result": result}))
        tmp.replace(p)  # atomic: a killed run never leaves half a chunk


def reproduce(out: str | Path, quick: bool = False, only: Iterable[str] | None = None, workers: int | None = None,
              backend: str = "local", address: str | None = None, progress: bool = True,
              seed: int = 0, report: bool = True) -> dict[str, Any]:
    """Run (or resume) the grid and write every output; returns the summary."""
    envs = list(only) if only else list(ENVS)
    for e in envs:
        if e not in ENVS:
            raise ParamError("only", f"{e!r}; accepted: {', '.join(ENVS)}")
    if backend not in ("local", "ray"):
        raise ParamError("backend", f"{backend!r}; accepted: local, ray")
    workers = max(1, workers or os.cpu_count() or 1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    cells = build_cells(envs, quick, seed)
    t0 = time.perf_counter()
    results: dict[str, dict[int, dict]] = defaultdict(dict)  # cell id -> lo -> chunk result
    stats = {"chunks": 0, "skipped": 0, "run": 0}
    sweeps = {c.id: c for c in cells if c.kind == "sweep"}

    def sweep_of(cell: Cell) -> dict:
        sid = Cell("sweep", sweep_spec(cell.spec), sweep=cell.sweep).id
        return results[sweeps[sid].id][0]["sweep"]

    def target_of(cell: Cell) -> float:
        # The best PA-MCTS return of the setting's Table 1 cells (fixed iterations, equal wall clock,
        # α swept at the evaluated budget), with the paper's search.
        best = [float(np.mean([r["return"] for r in rows_of(c, results)])) for c in cells
                if c.kind == "eval" and {"table", "wall", "matched"} & c.tags and c.spec.method == "pamcts"
                and c.auto and c.label == cell.label and c.spec.env == cell.spec.env and c.spec.backup == "mean"]
        if not best:
            raise RuntimeError(f"no PA-MCTS table cell for {cell.label}")
        return max(best)

    phases = [[c for c in cells if c.kind == "sweep"], [c for c in cells if c.kind in ("eval", "noisy")],
              [c for c in cells if c.kind == "finetune"]]
    total = sum(len(chunks(c)) for c in cells)
    bar = _Bar(progress, total)
    be = None
    try:
        for phase in phases:
            tasks = []
            for cell in phase:
                for lo, hi in chunks(cell):
                    stats["chunks"] += 1
                    task: dict[str, Any] = {"cell": cell, "lo": lo, "hi": hi}
                    if cell.kind == "eval" and cell.auto:
                        task["alpha"] = sweep_of(cell)["alpha"]
                    if cell.kind == "finetune":
                        task["target"] = target_of(cell)
                    done = store.get(cell, lo, hi, task)
                    if done is not None:
                        results[cell.id][lo] = done
                        stats["skipped"] += 1
                        bar.advance(skipped=True)
                        continue
                    tasks.append(task)
            if not tasks:
                continue
            if be is None:
                be = RayBackend(workers, address) if backend == "ray" else LocalBackend(workers)
            # Slowest first (fewer idle workers at the end of a phase): CartPole / LunarLander, big budgets.
            tasks.sort(key=lambda t: -_cost_hint(t["cell"]))
            for task, res in be.map_unordered(run_chunk, tasks):
                cell = task["cell"]
                store.put(cell, task["lo"], res)
                results[cell.id][task["lo"]] = res
                stats["run"] += 1
                bar.advance(info=f"{cell.spec.env} {cell.label} {cell.spec.method}")
    finally:
        bar.close()
        if be is not None:
            be.close()
    wall = time.perf_counter() - t0
    compute = sum(r.get("chunk_wall_s", 0.0) for c in cells for r in results[c.id].values())
    summary = {"out": str(out), "quick": quick, "envs": envs, "backend": backend, "workers": workers,
               "cells": len(cells), **stats, "wall_s": wall, "compute_s": compute,
               "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
               "command": "pamcts " + " ".join(sys.argv[1:]) if "reproduce" in sys.argv else "reproduce()"}
    if report:
        from agent.experiments.reproduce_report import write_outputs

        summary["files"] = write_outputs(out, cells, results, summary, sweep_of)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary


def rows_of(cell: Cell, results: dict[str, dict[int, dict]]) -> list[dict]:
    """The episode rows of ``cell`` in episode order."""
    return [r for lo in sorted(results[cell.id]) for r in results[cell.id][lo].get("rows", [])]


def _cost_hint(cell: Cell) -> float:
    """A rough relative cost of one chunk, to start the slow ones first (idle workers at a phase's end
    cost more than a good order saves). Units: iterations-equivalent model steps."""
    if cell.kind == "finetune":
        return 1e9
    s = cell.spec
    per_step = (s.iterations or 0) + 4000 * (s.budget_ms or 0)  # ~4k iterations per ms
    if cell.kind == "noisy" or cell.auto:
        per_step += 50  # the α sweep
    length = {"cartpole": 2500, "lunarlander": 1000}.get(s.env, 50)
    mult = 20 if s.method == "alphazero" else 1  # Python PUCT with network calls
    if s.env == "lunarlander":
        mult *= 30  # Box2D stepped from Python
    return mult * per_step * length


class _Bar:
    """A rich progress bar over chunks with an ETA (or nothing)."""

    def __init__(self, enabled: bool, total: int) -> None:
        self.p = None
        if enabled:
            from rich.console import Console
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self.p = Progress(TextColumn("reproduce"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                              TimeRemainingColumn(), TextColumn("{task.fields[info]}"),
                              console=Console(file=sys.stderr))
            self.task = self.p.add_task("cells", total=total, info="")
            self.p.start()

    def advance(self, skipped: bool = False, info: str = "") -> None:
        if self.p is not None:
            self.p.update(self.task, advance=1, info="(resumed)" if skipped else info)

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()


def optimum(env: str, sets: dict[str, str]) -> float:
    q = optimal_q(env, make_params(env, sets))
    return float(q.value(q.model.initial(None)))


def mean_se(xs: list[float]) -> tuple[float, float]:
    a = np.asarray(xs, dtype=float)
    return float(a.mean()), (float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else 0.0)


__all__ = ["FULL", "PAPER", "QUICK", "SETTINGS", "Cell", "build_cells", "reproduce", "run_chunk"]
