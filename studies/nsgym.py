"""NS-Gym side by side: our PA-MCTS agent (``agent.nsgym``) against NS-Gym's own MCTS and PAMCTS baselines.

Every agent plays the same NS-Gym envs, seeds and notification levels (full: change and delta
notification, the planning env carries the current params; flag: change flags only; none), through the
competition's interface (``get_action(obs, env.get_planning_env())``). Reported per cell: mean return ±
s.e. over the episodes, mean and p99 decision ms (the agent's call only, not the env's step nor
``get_planning_env``), and for FrozenLake the two exact values of the schedule computed by our own DP:
backward induction knowing the schedule, and the per-step policy that is optimal if the current slip
stayed for the steps left (γ = 0.99 breaking the ties with stalling), both evaluated exactly on the
true schedule.

Agents: ``ours-iter`` (our agent at NS-Gym's iterations per decision), ``ours-10x`` (10 times them: more
budget must not hurt), ``ours-20ms`` (a 20 ms budget),
``mcts`` (``ns_gym.benchmark_algorithms.MCTS`` with the competition template's settings) and ``pamcts``
(``ns_gym.benchmark_algorithms.PAMCTS`` with the same search settings, α = 0.5 and our stale Q as its
``q_value_fn``). NS-Gym's agents only see the planning env, which under flag-only holds the initial
params as under none, so their flag cells are their none cells and are not run twice.

    python studies/nsgym.py --cells lake,cart,lake-fast,lake-slow,cart-fast --episodes 6 --workers 2
    # (the committed run: the command is in results/nsgym.md)
    python studies/nsgym.py --episodes 2 --cells lake --out /tmp/nsgym   # a quick look
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.worlds.nsgym import LAKE_MAP, LEVELS, SCENARIOS

AGENTS = ("ours-iter", "ours-10x", "ours-20ms", "mcts", "pamcts")
#: Our agents' budgets: NS-Gym's iterations per decision times this, or a time budget.
OURS = {"ours-iter": {"times": 1}, "ours-10x": {"times": 10}, "ours-20ms": {"budget_ms": 20.0}}
#: More ``get_agent`` options for our agents, over their budgets (``--ours``; none: its defaults).
OURS_OPTIONS: dict[str, Any] = {}


@dataclass(frozen=True)
class Cell:
    """One NS-Gym env as built in the competition's examples (or a drift variant of one)."""

    name: str
    env_id: str
    summary: str
    build: Callable[[str], Any]  # notification level -> NS-Gym env
    mcts: dict[str, float]  # NS-Gym MCTS settings d, m, c, gamma
    agents: tuple[str, ...] = AGENTS
    lake_k: float | None = None  # slip grids: the intended-move decrement per step (exact values)
    spec: str = "frozenlake"  # the registered spec of the scenario (exact values are computed on its tables)
    sets: dict[str, str] = field(default_factory=dict)  # its initial params
    extra: dict[str, Any] = field(default_factory=dict)


LAKE_MCTS = {"d": 50, "m": 100, "c": 1.4, "gamma": 0.99}
CART_MCTS = {"d": 5, "m": 20, "c": 1.4, "gamma": 0.99}


def _cell(name: str, mcts: dict[str, float], agents: tuple[str, ...] = AGENTS, lake_k: float | None = None) -> Cell:
    """The benchmark cell of NS-Gym scenario ``name`` (agent.worlds.nsgym, the simulator's ``--nsgym`` worlds)."""
    sc = SCENARIOS[name]
    return Cell(name, sc.env_id, sc.summary, sc.build, mcts, agents=agents, lake_k=lake_k, spec=sc.env,
                sets=dict(sc.sets))


CELLS = {
    "lake": _cell("lake", LAKE_MCTS, lake_k=0.025),
    "cart": _cell("cart", CART_MCTS),
    "lake-slow": _cell("lake-slow", LAKE_MCTS, lake_k=0.01),
    "lake-fast": _cell("lake-fast", LAKE_MCTS, lake_k=0.05),
    "cliff": _cell("cliff", LAKE_MCTS),
    "bridge": _cell("bridge", LAKE_MCTS, lake_k=0.1),
    "cart-fast": _cell("cart-fast", CART_MCTS),
    "acrobot": _cell("acrobot", CART_MCTS),
    "mountaincar": _cell("mountaincar", CART_MCTS),
}


# -- exact values (FrozenLake) -----------------------------------------------------------------------


def slip_ahead_of(start: Any, k: float, t: int) -> Any:
    """The params of the move at step ``t``: NS-Gym applies the update (p - k) before each move."""
    from agent.envs.nsgym import slip_ahead

    return slip_ahead(start, {"p": -k}, t + 1)


def lake_exact(k: float, steps: int = 100, spec: str = "frozenlake", sets: dict[str, str] | None = None
               ) -> dict[str, float]:
    """The schedule-aware optimum and the value of acting as if the current slip stayed (our DP) of the slip
    grid ``spec`` from ``sets`` (default: the lake's map at p = 1)."""
    from agent.envs import get as get_env
    from agent.policies.optimal import q_values, schedule_q

    grid = get_env(spec)
    start = grid.make_params(sets if sets is not None else {"map": "/".join(LAKE_MAP), "p": "1"})

    tables = [grid.make_model(slip_ahead_of(start, k, t)).tables for t in range(steps)]
    first = tables[0].start
    aware = float(schedule_q(tables)[0][first].max())
    # at step t, greedy on the γ = 0.99 optimum of the model frozen at p_t for the steps left
    greedy = [np.argmax(q_values(tables[t], steps, 0.99)[t], axis=1) for t in range(steps)]
    stays = float(schedule_q(tables, policy=greedy)[0][first, greedy[0][first]])
    return {"schedule_aware": aware, "slip_stays": stays}


# -- agents ------------------------------------------------------------------------------------------


def make_player(cell: Cell, agent: str) -> Callable[[Any, Any], int]:
    """``act(obs, planning_env) -> action`` of one agent on ``cell``."""
    from agent.envs import get as get_env
    from agent.nsgym import spec_for

    if agent.startswith("ours"):
        from agent.nsgym import get_agent

        budget = OURS[agent]
        opts = ({"iterations": int(cell.mcts["m"]) * budget["times"], "budget_ms": None} if "times" in budget
                else {"budget_ms": budget["budget_ms"]})
        ours = get_agent(cell.env_id, **{**opts, **OURS_OPTIONS})
        return ours.get_action
    if agent == "ddqn":
        return nsgym_ddqn(cell.env_id)
    from ns_gym.benchmark_algorithms import MCTS, PAMCTS

    m = cell.mcts
    if agent == "mcts":
        def mcts_act(obs: Any, env: Any) -> int:
            return int(MCTS(env, obs["state"], d=m["d"], m=m["m"], c=m["c"], gamma=m["gamma"]).search()[0])

        return mcts_act
    q_fn = _stale_q_fn(cell)
    model = get_env(spec_for(cell.env_id).name).make_model()
    # the sizes are read only by NS-Gym's DDQN wiring, which a q_value_fn replaces
    n_s = model.tables.n_cells if getattr(model, "tables", None) is not None else 4
    pa = PAMCTS(alpha=0.5, mcts_iter=m["m"], mcts_search_depth=m["d"], mcts_discount_factor=m["gamma"],
                mcts_exploration_constant=m["c"], state_space_size=n_s, action_space_size=model.n_actions,
                q_value_fn=q_fn)
    return lambda obs, env: int(pa.act(obs["state"], env))


#: The DDQN networks NS-Gym ships (``ns_gym/benchmark_algorithms/DDQN/DDQN_models``, trained on its stationary
#: deterministic envs) that its DDQN baseline plays, by env id: of each env's files, one that scored best greedy on
#: the env's cell, seeds 42-51, a choice in the baseline's favour (docs/nsgym.md, "The competition's criteria").
NSGYM_DDQN = {
    "FrozenLake-v1": "FrozenLake_DDQN_Determenistic_3Layers_64_Units.pth",
    "CartPole-v1": "CartPole_DDQN_Determenistic.pth",
    "CliffWalking-v1": "CliffWalking_DDQN_Determenistic_3Layers_64_Units.pth",
    "ns_gym/Bridge-v0": "Bridge_DDQN_Determenistic_3Layers_64_Units_08_04_24.pth",
    "Acrobot-v1": "Acrobot_DDQN_Determenistic_3Layers_64_Units.pth",
    "MountainCar-v0": "MountainCar_DDQN_Determenistic_3Layers_64_Units.pth",
}


def nsgym_ddqn(env_id: str, file: str | None = None) -> Callable[[Any, Any], int]:
    """``act(obs, planning_env) -> action`` of NS-Gym's DDQN baseline (``ns_gym.benchmark_algorithms.DDQN``'s
    ``DQNAgent``, greedy) on its shipped network for ``env_id`` (``file``: another of its files). The network's
    layers and sizes are read off the weights; a discrete state goes in as an ``int`` (NS-Gym one-hot encodes it)."""
    import ns_gym
    import torch
    from ns_gym.benchmark_algorithms.DDQN.DDQN import DQN, DQNAgent

    path = Path(ns_gym.__file__).parent / "benchmark_algorithms" / "DDQN" / "DDQN_models" / (file or NSGYM_DDQN[env_id])
    weights = torch.load(path, map_location="cpu", weights_only=True)
    shapes = [v.shape for k, v in weights.items() if k.endswith("weight")]
    net = DQN(int(shapes[0][1]), int(shapes[-1][0]), num_layers=len(shapes), num_hidden_units=int(shapes[0][0]), seed=0)
    net.load_state_dict(weights)
    agent = DQNAgent(net.state_size, net.action_size, seed=0, model=net)

    def act(obs: Any, env: Any) -> int:
        s = obs["state"] if isinstance(obs, dict) else obs
        return int(agent.act(int(s) if np.ndim(s) == 0 else np.asarray(s, dtype=np.float32)))

    return act


def _stale_q_fn(cell: Cell) -> Callable[[Any, Any], np.ndarray]:
    """Our stale Q (value iteration at p = 1 on the lake; the shipped DQN on CartPole) as NS-Gym's ``q_value_fn``."""
    from agent.envs import get
    from agent.envs.nsgym import env_time
    from agent.nsgym import spec_for
    from agent.policies.stale import stale_q

    spec = spec_for(cell.env_id)
    fns: dict[Any, Any] = {}

    def q(state: Any, env: Any) -> np.ndarray:
        params = get(spec.name).params_from_dict(spec.nsgym.read(env))
        base = spec.stationary_params(params)
        if base not in fns:
            fns[base] = stale_q(spec.name, "stale-vi" if spec.tabular else "dqn", None, params)
        s = spec.nsgym.state(env, state)
        if spec.tabular:
            s = s._replace(moves=env_time(env))
        return np.asarray(fns[base](s), dtype=np.float64)

    return q


# -- episodes ----------------------------------------------------------------------------------------


def play(cell: Cell, agent: str, level: str, episodes: int, seed0: int = 42) -> dict[str, Any]:
    """``episodes`` episodes of ``agent`` on ``cell`` at ``level`` (seeds ``seed0`` on); returns and timings."""
    act = make_player(cell, agent)
    env = cell.build(level)
    returns, ms = [], []
    for ep in range(episodes):
        seed = seed0 + ep
        np.random.seed(seed)  # NS-Gym's MCTS draws from the global generators
        random.seed(seed)
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            planning = env.get_planning_env()
            t0 = time.perf_counter()
            action = act(obs, planning)
            ms.append((time.perf_counter() - t0) * 1e3)
            obs, reward, term, trunc, _ = env.step(action)
            total += float(getattr(reward, "reward", reward))
            done = term or trunc
        returns.append(total)
    r = np.asarray(returns)
    se = float(r.std(ddof=1) / np.sqrt(len(r))) if len(r) > 1 else 0.0
    return {"cell": cell.name, "agent": agent, "level": level, "episodes": episodes,
            "seeds": [seed0, seed0 + episodes - 1], "returns": returns, "mean": float(r.mean()), "se": se,
            "decisions": len(ms), "ms_mean": float(np.mean(ms)), "ms_p99": float(np.percentile(ms, 99))}


def _task(args: tuple[str, str, str, int, dict[str, Any], int]) -> dict[str, Any]:
    name, agent, level, n, ours, seed0 = args
    warnings.filterwarnings("ignore")
    OURS_OPTIONS.clear()
    OURS_OPTIONS.update(ours)  # a spawned worker starts with the module's empty options
    t0 = time.perf_counter()
    row = play(CELLS[name], agent, level, n, seed0)
    row["wall_s"] = time.perf_counter() - t0
    return row


def run(cells: list[str], agents: list[str], episodes: int, lake_episodes: int, workers: int,
        log: Callable[[str], None], levels: tuple[str, ...] = LEVELS, seed0: int = 42) -> dict:
    """Every agent of every cell at every level of ``levels``; NS-Gym's agents' flag cells are their none cells."""
    tasks, exact = [], {}
    for name in cells:
        cell = CELLS[name]
        if cell.lake_k is not None:
            exact[name] = lake_exact(cell.lake_k, spec=cell.spec, sets=cell.sets or None)
            log(f"{name}: exact {exact[name]}")
        for agent in (a for a in cell.agents if a in agents):
            n = lake_episodes if (cell.lake_k is not None and agent.startswith("ours")) else episodes
            tasks += [(name, agent, level, n, dict(OURS_OPTIONS), seed0) for level in levels
                      if not (agent in ("mcts", "pamcts") and level == "flag")]
    rows = []
    if workers > 1:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            done = pool.imap_unordered(_task, tasks)
            rows = [_logged(row, log) for row in done]
    else:
        rows = [_logged(_task(t), log) for t in tasks]
    order = {t[:3]: i for i, t in enumerate(tasks)}
    rows.sort(key=lambda r: order[(r["cell"], r["agent"], r["level"])])
    return {"rows": rows, "exact": exact}


def _logged(row: dict[str, Any], log: Callable[[str], None]) -> dict[str, Any]:
    log(f"{row['cell']} {row['agent']} {row['level']}: {row['mean']:.3f} ± {row['se']:.3f} ({row['episodes']} ep), "
        f"{row['ms_mean']:.2f} ms mean, {row['ms_p99']:.2f} p99, {row['wall_s']:.0f} s")
    return row


# -- report ------------------------------------------------------------------------------------------


def _row(rows: list[dict], cell: str, agent: str, level: str) -> dict | None:
    if agent in ("mcts", "pamcts") and level == "flag":
        level = "none"
    return next((r for r in rows if r["cell"] == cell and r["agent"] == agent and r["level"] == level), None)


def _present(rows: list[dict[str, Any]], name: str) -> list[str]:
    """The agents of cell ``name`` that have rows, in :data:`AGENTS` order."""
    return [a for a in CELLS[name].agents if any(r["cell"] == name and r["agent"] == a for r in rows)]


def table(result: dict[str, Any], command: str) -> str:
    """The markdown report: one line per (cell, level), ours beside theirs, the time ratio."""
    rows = result["rows"]
    out = ["# NS-Gym: our PA-MCTS agent beside NS-Gym's MCTS and PAMCTS", "",
           f"`{command}` — {result['machine']}. Return: mean ± s.e. over the episodes (seeds from 42); ms: the "
           "agent's decision call, mean / p99. ratio: our mean decision ms at NS-Gym's iterations over NS-Gym's "
           "MCTS's. NS-Gym's agents see only the planning env, identical under flag and none: their flag "
           "column repeats none.", ""]
    for name in dict.fromkeys(r["cell"] for r in rows):
        cell = CELLS[name]
        out += [f"## {name}: {cell.summary}", ""]
        if name in result["exact"]:
            e = result["exact"][name]
            out += [f"Exact (our DP over the 100 steps): schedule-aware optimum **{e['schedule_aware']:.3f}**; "
                     f"optimal-if-the-slip-stayed **{e['slip_stays']:.3f}**.", ""]
        agents = _present(rows, name)
        out += ["| level | " + " | ".join(agents) + " | ratio |", "|---|" + "---|" * (len(agents) + 1)]
        for level in LEVELS:
            cells, ratio = [], ""
            for agent in agents:
                r = _row(rows, name, agent, level)
                cells.append("—" if r is None else f"{r['mean']:.3f} ± {r['se']:.3f} ({r['episodes']} ep; "
                                                   f"{r['ms_mean']:.2f} / {r['ms_p99']:.2f} ms)")
            ours, theirs = _row(rows, name, "ours-iter", level), _row(rows, name, "mcts", level)
            if ours and theirs:
                ratio = f"1/{theirs['ms_mean'] / ours['ms_mean']:.0f}"
            out.append(f"| {level} | " + " | ".join(cells) + f" | {ratio} |")
        out.append("")
    return "\n".join(out)


def figure(result: dict[str, Any], path: Path) -> bool:
    """Return per notification level, ours beside theirs, with FrozenLake's exact values as lines; whether there
    was a lake or CartPole cell to draw (the only ones drawn)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["rows"]
    names = [n for n in ("lake", "cart") if any(r["cell"] == n for r in rows)]
    if not names:
        return False
    fig, axes = plt.subplots(1, len(names), figsize=(6 * len(names), 4), squeeze=False)
    colors = {"ours-iter": "tab:blue", "ours-10x": "tab:purple", "ours-20ms": "tab:cyan", "mcts": "tab:red",
              "pamcts": "tab:orange"}
    for ax, name in zip(axes[0], names, strict=True):
        cell = CELLS[name]
        agents = _present(rows, name)
        width = 0.8 / len(agents)
        for i, agent in enumerate(agents):
            got = [_row(rows, name, agent, lv) for lv in LEVELS]
            x = np.arange(len(LEVELS)) + (i - (len(agents) - 1) / 2) * width
            ax.bar(x, [g["mean"] if g else 0 for g in got], width, yerr=[g["se"] if g else 0 for g in got],
                   color=colors[agent], label=agent, capsize=3)
        if name in result["exact"]:
            e = result["exact"][name]
            ax.axhline(e["schedule_aware"], color="k", ls="--", lw=1, label=f"optimum {e['schedule_aware']:.3f}")
            ax.axhline(e["slip_stays"], color="gray", ls=":", lw=1, label=f"if the slip stayed {e['slip_stays']:.3f}")
        ax.set_xticks(np.arange(len(LEVELS)), [f"{lv} notification" for lv in LEVELS])
        ax.set_ylabel("return (mean ± s.e.)")
        ax.set_title(cell.summary, fontsize=9)
        top = max([r["mean"] + r["se"] for r in rows if r["cell"] == name] + [1.0])
        ax.set_ylim(0, 1.35 * top)
        ax.legend(fontsize=7, loc="upper center", ncol=3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return True


def merged(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """``old`` with ``new``'s rows in place of the rows of the same (cell, agent, level); commands joined."""
    keys = {(r["cell"], r["agent"], r["level"]) for r in new["rows"]}
    rows = [r for r in old["rows"] if (r["cell"], r["agent"], r["level"]) not in keys] + new["rows"]
    order = {name: i for i, name in enumerate(CELLS)}
    rows.sort(key=lambda r: (order[r["cell"]], AGENTS.index(r["agent"]), LEVELS.index(r["level"])))
    return {**old, "rows": rows, "exact": {**old["exact"], **new["exact"]},
            "command": f"{old['command']}, then {new['command']}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cells", default="lake,cart", help=f"comma-separated, from {', '.join(CELLS)}")
    ap.add_argument("--episodes", type=int, default=10, help="episodes per cell (seeds --seed, --seed + 1, ...)")
    ap.add_argument("--seed", type=int, default=42, help="the first episode seed (default 42)")
    ap.add_argument("--lake-episodes", type=int, default=30, help="episodes of our agents on FrozenLake cells")
    ap.add_argument("--agents", default=",".join(AGENTS), help="comma-separated agents to run")
    ap.add_argument("--levels", default=",".join(LEVELS), help=f"comma-separated, from {', '.join(LEVELS)}")
    ap.add_argument("--ours", default="{}", metavar="JSON",
                    help='more get_agent options for our agents, e.g. \'{"gamma": 1.0, "leaf": "discounted"}\'')
    ap.add_argument("--name", default="nsgym", help="the result files' stem (default nsgym: results/nsgym.md)")
    ap.add_argument("--merge", action="store_true",
                    help="replace only the rows run now in --out's nsgym.json (the rest are kept)")
    ap.add_argument("--workers", type=int, default=1, help="processes (timings are then taken side by side)")
    ap.add_argument("--out", type=Path, default=Path("results"))
    args = ap.parse_args(argv)
    cells = [c.strip() for c in args.cells.split(",") if c.strip()]
    for c in cells:
        if c not in CELLS:
            print(f"error: --cells: unknown cell {c!r}; accepted: {', '.join(CELLS)}", file=sys.stderr)
            return 2
    if args.episodes < 2 or args.lake_episodes < 2:
        print("error: --episodes and --lake-episodes must be >= 2 (a standard error needs two)", file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore")
    import os
    import platform

    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    if not set(agents) <= set(AGENTS):
        print(f"error: --agents: accepted: {', '.join(AGENTS)}", file=sys.stderr)
        return 2
    try:
        OURS_OPTIONS.update(json.loads(args.ours))
    except (ValueError, TypeError):
        print(f"error: --ours: {args.ours!r} is not a JSON object of get_agent options", file=sys.stderr)
        return 2
    levels = tuple(lv.strip() for lv in args.levels.split(",") if lv.strip())
    if not levels or not set(levels) <= set(LEVELS):
        print(f"error: --levels: accepted: {', '.join(LEVELS)}", file=sys.stderr)
        return 2
    result = run(cells, agents, args.episodes, args.lake_episodes, max(1, args.workers),
                 lambda s: print(s, flush=True), levels, args.seed)
    result["machine"] = (f"{platform.machine()}, {os.cpu_count()} CPUs shared with other jobs (loaded), "
                         f"Python {platform.python_version()}")
    command = "python studies/nsgym.py " + " ".join(argv if argv is not None else sys.argv[1:])
    result["command"] = command
    md, js = args.out / f"{args.name}.md", args.out / f"{args.name}.json"
    png = args.out / "figures" / f"{args.name}.png"
    if args.merge and js.exists():
        result = merged(json.loads(js.read_text()), result)
        command = result["command"]
    args.out.mkdir(parents=True, exist_ok=True)
    js.write_text(json.dumps(result, indent=1) + "\n")
    md.write_text(table(result, command) + "\n")
    drawn = figure(result, png)
    print(f"wrote {md}, {js}" + (f", {png}" if drawn else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
