"""The grid of ``pamcts reproduce``: what is run, as data; nothing here runs it.

The paper's numbers (Table 1, the runtime tables) and settings, the α-selection options and the
grid of each environment (``FULL``; ``QUICK`` for ``--quick``), the noisy-model experiment, and the
:class:`Cell` (one unit of work, identified by a hash of what defines it) with :func:`build_cells`,
which lists every cell of a run. The runner (:mod:`agent.experiments.reproduce`) and the report
(:mod:`agent.experiments.reproduce_report`) both read it.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

from agent.alpha import SweepConfig
from agent.envs import get as get_env
from agent.experiments.evaluate import EvalSpec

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

#: The paper's runtime tables (seconds, PA-MCTS with α-selection per iteration count; re-training).
PAPER_RUNTIME: dict[str, dict[str, float]] = {
    "cartpole": {"5": 2.57, "10": 4.35, "15": 3.51, "25": 9.60, "50": 25.50, "100": 48.73, "200": 100.0,
                 "300": 248.8, "Re-train DDQN": 430.0, "Re-train AlphaZero": 31800.0},
    "frozenlake": {"5": 0.001, "10": 0.002, "15": 0.005, "25": 0.006, "50": 0.007, "100": 0.012, "200": 0.029,
                   "500": 0.08, "1000": 0.3, "1500": 0.41, "2000": 0.645, "3000": 0.856,
                   "Re-train DDQN": 1865.75, "Re-train AlphaZero": 3900.0},
    "cliffwalking": {"5": 0.019, "10": 0.032, "15": 0.038, "20": 0.392, "25": 0.401, "50": 0.071, "100": 0.113,
                     "200": 0.218, "500": 0.570, "1000": 0.919, "Re-train DDQN": 2916.864,
                     "Re-train AlphaZero": 6097.156},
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


#: UCB1 c of the search with the paper's rollout policies (``--rollout paper``), tuned on held-out
#: episodes (``--seed 7``) over c ∈ {1, 3, 10, 30}; see docs/reproduction.md.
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
    sweep: SweepConfig = SweepConfig()
    stale_q_rollouts: bool = False  # also PA-MCTS with rollouts ε-greedy on the stale Q
    bellman: bool = False  # also MCTS / PA-MCTS with Bellman backups, γ = 1
    # Also MCTS / PA-MCTS with the hand-written rollout policy of the paper's code (tabular), at this c
    # (tuned on held-out episodes, see docs/reproduction.md); None: not run.
    paper_rollout_c: float | None = None
    runtime_setting: str | None = None  # the changed setting of the runtime table / DDQN fine-tuning
    finetune_max_s: float = 600.0
    settings: tuple[str, ...] | None = None  # a subset of SETTINGS (None: all)


FULL: dict[str, EnvGrid] = {
    "cartpole": EnvGrid(episodes=30, table_iterations=300, az_iterations=100, az_episodes=10, wall_ms=1.0,
                        fig_iterations=(25, 100, 300), fig_alphas=(0.0, 0.5), fig_episodes=10,
                        extra_iterations=(25, 100), sweep=SweepConfig(episodes=4, horizon=200), runtime_setting="g=50",
                        finetune_max_s=300.0),
    "frozenlake": EnvGrid(episodes=100, table_iterations=3000, az_iterations=100, wall_ms=10.0,
                          fig_iterations=(25, 100, 500, 3000), fig_episodes=100, extra_iterations=(25, 100, 500),
                          stale_q_rollouts=True, bellman=True, runtime_setting="p=19/30",
                          sweep=SweepConfig(iterations=100), paper_rollout_c=PAPER_ROLLOUT_C["frozenlake"],
                          finetune_max_s=300.0),
    "cliffwalking": EnvGrid(episodes=100, table_iterations=1000, az_iterations=100, wall_ms=10.0,
                            fig_iterations=(25, 100, 1000), fig_episodes=100, extra_iterations=(25, 100),
                            stale_q_rollouts=True, bellman=True, runtime_setting="p=0.2",
                            sweep=SweepConfig(iterations=100), paper_rollout_c=PAPER_ROLLOUT_C["cliffwalking"],
                            finetune_max_s=300.0),
    "lunarlander": EnvGrid(episodes=30, table_iterations=20, az_iterations=20, wall_ms=20.0, fig_iterations=(),
                           baseline_episodes=5, max_depth=30,
                           sweep=SweepConfig(grid=(0.0, 0.5, 0.9, 1.0), iterations=5, episodes=4, horizon=1000)),
}

#: ``--quick``: a minutes-long subset with the same code paths (used by the tests).
QUICK: dict[str, EnvGrid] = {
    "cartpole": EnvGrid(episodes=2, table_iterations=10, az_iterations=5, wall_ms=0.5, fig_iterations=(5, 10),
                        fig_alphas=(0.0, 0.5), extra_iterations=(5,), max_depth=50,
                        sweep=SweepConfig(grid=(0.0, 0.5, 1.0), iterations=5, episodes=1, horizon=20),
                        runtime_setting="g=50", finetune_max_s=5.0, settings=("g=9.8", "g=50")),
    "frozenlake": EnvGrid(episodes=4, table_iterations=50, az_iterations=10, wall_ms=1.0, fig_iterations=(10, 50),
                          fig_alphas=(0.0, 0.5), extra_iterations=(10,), stale_q_rollouts=True, bellman=True,
                          paper_rollout_c=PAPER_ROLLOUT_C["frozenlake"],
                          sweep=SweepConfig(grid=(0.0, 0.5, 1.0), iterations=10, episodes=2, horizon=30),
                          runtime_setting="p=1/3", finetune_max_s=5.0, settings=("p=1", "p=1/3")),
    "cliffwalking": EnvGrid(episodes=3, table_iterations=20, az_iterations=10, wall_ms=1.0, fig_iterations=(20,),
                            fig_alphas=(0.0,), sweep=SweepConfig(grid=(0.0, 1.0), iterations=5, episodes=1, horizon=30),
                            settings=("p=0.1",)),
    "lunarlander": EnvGrid(episodes=1, table_iterations=2, az_iterations=2, wall_ms=2.0, fig_iterations=(),
                           max_depth=5, sweep=SweepConfig(grid=(0.5, 1.0), iterations=2, episodes=1, horizon=5),
                           settings=("wind=10",)),
}

NOISE_SIGMAS = (0.1, 1.0, 10.0)


@dataclass(frozen=True)
class NoisyGrid:
    """The noisy-model experiment (CartPole): perceived gravity = true + N(0, σ), drawn per episode."""

    settings: tuple[str, ...] = ("g=50", "g=500")
    sigmas: tuple[float, ...] = NOISE_SIGMAS
    iterations: int = 100
    az_iterations: int = 50
    episodes: int = 10
    sweep: SweepConfig = SweepConfig(grid=tuple(round(0.1 * i, 1) for i in range(11)), episodes=4, horizon=100)


NOISY_FULL = NoisyGrid()
NOISY_QUICK = NoisyGrid(settings=("g=50",), sigmas=(1.0,), iterations=5, az_iterations=5, episodes=2,
                        sweep=SweepConfig(grid=(0.0, 1.0), iterations=5, episodes=1, horizon=10))

#: What the grid's cells leave out means the paper's algorithm (the grid reproduces the paper; its cells that
#: measure other searches say so): a cell's identity is its fields that differ from these.
PAPER_BASE = {"method": "mcts", "backup": "mean", "reuse": False, "preset": "paper"}
_SPEC_DEFAULTS = {k: v for k, v in asdict(EvalSpec(env="cartpole", **PAPER_BASE)).items() if k != "env"}
_SWEEP_DEFAULTS = asdict(SweepConfig())
_SWEEP_BASE = ("grid", "iterations", "episodes", "horizon")  # always part of a sweep's identity


# ---------------------------------------------------------------------------------------------
# Cells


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
    sweep: SweepConfig | None = None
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


def sweep_spec(spec: EvalSpec) -> EvalSpec:
    """The spec of the α sweep an auto-α evaluation needs: its setting and search options, nothing else."""
    keep = {k: getattr(spec, k) for k in ("env", "sets", "seed", "c", "share", "max_depth", "q_source", "checkpoint",
                                          "rollout", "backup", "gamma", "preset", "leaf", "max_steps")}
    return EvalSpec(**{**PAPER_BASE, **keep, "method": "mcts", "episodes": 1, "iterations": 1})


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
        tabular = get_env(env).tabular
        labels = g.settings or tuple(SETTINGS[env])
        for label in labels:
            sets = SETTINGS[env][label]
            base = EvalSpec(env=env, sets=sets, episodes=g.episodes, seed=seed, max_depth=g.max_depth, **PAPER_BASE)
            base_eps = g.baseline_episodes or g.episodes
            def ev(method: str, *tags: str, auto: bool = False, _base: EvalSpec = base, _g: EnvGrid = g,
                   _label: str = label, sweep: SweepConfig | None = None, **kw: Any) -> None:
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
            if tabular:
                ev("optimal", "table")
                # Besides the paper's low-iteration sweep: α swept at the evaluated budget itself.
                ev("pamcts", "matched", auto=True, iterations=g.table_iterations,
                   sweep=replace(g.sweep, iterations=g.table_iterations))
            if tabular and g.paper_rollout_c is not None:  # the paper's code's rollout policy
                pr = {"rollout": "paper", "c": g.paper_rollout_c, "gamma": PAPER_ROLLOUT_GAMMA.get(env)}
                ev("mcts", "paperroll", iterations=g.table_iterations, **pr)
                # Its α is swept at the evaluated budget with 32 episodes a round: at 100 iterations the
                # sweep prefers the middle α that mix the stale Q with a weak search (see docs/reproduction.md).
                ev("pamcts", "paperroll", auto=True, iterations=g.table_iterations,
                   sweep=replace(g.sweep, iterations=g.table_iterations, episodes=PAPER_ROLLOUT_SWEEP_EPISODES), **pr)
            if not tabular:  # the α sweep's score of the env's best preset, where it is not the paper's
                best = SweepConfig.for_preset(get_env(env).preset()).resolved(get_env(env).make_model()).score
                if best != g.sweep.score:
                    ev("pamcts", "defaults", auto=True, iterations=g.table_iterations,
                       sweep=replace(g.sweep, score=best))
            if g.bellman:  # PA-MCTS at the table's budget with Bellman backups and graph reuse
                ev("pamcts", "bellmantable", auto=True, iterations=g.table_iterations, backup="bellman", gamma=1.0,
                   reuse=True)
            for it in g.extra_iterations:
                ev("pamcts", "extra", auto=True, iterations=it)
                if g.paper_rollout_c is not None:
                    ev("pamcts", "extra", auto=True, iterations=it, rollout="paper", c=g.paper_rollout_c,
                       gamma=PAPER_ROLLOUT_GAMMA.get(env))
                if g.stale_q_rollouts:
                    ev("pamcts", "extra", auto=True, iterations=it, rollout="stale-q")
                if g.bellman:  # Bellman backups over the known tables, undiscounted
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
                if tabular:  # besides the paper's low-iteration sweep: α swept at this budget itself,
                    # with the grid's episodes a round and with as many as the paper-rollout column's sweep
                    for tag, n in (("figmatched", g.sweep.episodes), ("figmatched32", PAPER_ROLLOUT_SWEEP_EPISODES)):
                        ev("pamcts", tag, auto=True, iterations=it, episodes=g.fig_episodes or g.episodes,
                           sweep=replace(g.sweep, iterations=it, episodes=n))
                # α swept at this budget and pruned by racing (paired z-tests) instead of halving
                ev("pamcts", "figraced", auto=True, iterations=it, episodes=g.fig_episodes or g.episodes,
                   sweep=replace(g.sweep, iterations=it, racing=RACING_Z))
                if tabular:  # α swept at this budget, scored exactly on the tables (no episodes)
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
                                max_depth=grids["cartpole"].max_depth, **PAPER_BASE)
                for method, kw in (("mcts", {"iterations": ng.iterations}), ("dqn", {}),
                                   ("alphazero", {"iterations": ng.az_iterations}),
                                   ("pamcts", {"iterations": ng.iterations})):
                    add(Cell("noisy", replace(base, method=method, **kw), auto=method == "pamcts",
                             sweep=ng.sweep if method == "pamcts" else None, sigma=sigma, label=label), "noisy")
    return list(cells.values())


__all__ = ["FULL", "NOISY_FULL", "NOISY_QUICK", "PAPER", "PAPER_RUNTIME", "QUICK", "RACING_Z", "SETTINGS", "Cell",
           "EnvGrid", "NoisyGrid", "build_cells", "sweep_spec"]
