"""The AAMAS 2026 competition's criteria on NS-Gym's cells: our agent against NS-Gym's MCTS and PAMCTS.

For every cell (``studies/nsgym.py``'s: NS-Gym's envs with their drifts) and notification level, each agent plays
``--episodes`` episodes (seeds ``--seed`` on, NS-Gym's global generators seeded per episode) and is scored by
the competition's four criteria:

* **performance**: return, mean ± s.e.;
* **adaptability**: regret against the oracle (its mean return minus the agent's) and recovery time: the first
  step from which the agent's mean cumulative reward stays at most 1 s.e. (the two curves' combined s.e.) below
  the oracle's to the end of the episodes ("never" where it does not; above the oracle counts as recovered).
  The oracle: on the slip grids (the lakes, the Bridge) the exact schedule-aware optimal policy (backward
  induction knowing the schedule, our DP), played in the same env; elsewhere our agent told the true params at
  every step (NS-Gym's full notification) at 10x NS-Gym's iterations, the same oracle at every level;
* **resilience**: ``ours-frozen``, our agent with its estimate frozen at the first change (``freeze_after=1``:
  from step 1 on it plans on what it believed then), and ``stale``, a frozen policy: greedy on the stale Q alone
  (our shipped Double DQN learned on the stationary env, value iteration at p = 1 on the slip grids: the role of
  NS-Gym's DDQN baseline; it reads nothing of the change, so it plays one row for every level), and ``ddqn``,
  NS-Gym's DDQN baseline itself (``ns_gym.benchmark_algorithms.DDQN``, greedy, on the network NS-Gym ships for the
  env: ``studies/nsgym.py``'s ``NSGYM_DDQN``; one row likewise);
* **efficiency**: CPU seconds and wall ms a decision (the agent's call only), and the peak resident memory of
  the process that played the row (each row in a fresh process).

Agents: ``ours`` (``get_agent`` with no option: 20 ms a decision), ``ours-iter`` (NS-Gym's iterations),
``ours-frozen``, ``stale``, ``ddqn``, ``mcts``, ``pamcts`` (as in ``studies/nsgym.py``) and the ``oracle``. NS-Gym's
agents see only the planning env, so their flag rows are their none rows.

    .venv/bin/python benchmarks/nsgym.py --cells lake,cart,bridge,acrobot,mountaincar --out results
    .venv/bin/python benchmarks/nsgym.py --cells bridge --episodes 3 --out /tmp/nsgym   # a quick look
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import random
import resource
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
import nsgym as study  # noqa: E402  (studies/nsgym.py: the cells and NS-Gym's players)

AGENTS = ("ours", "ours-iter", "ours-frozen", "stale", "ddqn", "mcts", "pamcts", "oracle")
LEVELS = ("full", "flag", "none")
SLIP_GRIDS = {"frozenlake", "bridge"}


def exact_policy(cell: study.Cell, steps: int) -> list[np.ndarray]:
    """The schedule-aware optimal policy ``policy[t][cell]`` of a slip-grid cell (its p falls ``lake_k`` a move)."""
    from agent.envs import get as get_env
    from agent.policies.optimal import schedule_q

    grid = get_env(cell.spec)
    start = grid.make_params(cell.sets or {"map": "/".join(study.LAKE_MAP), "p": "1"})
    tables = [grid.make_model(study.slip_ahead_of(start, cell.lake_k, t)).tables for t in range(steps)]
    return [q.argmax(axis=1) for q in schedule_q(tables)]


def player(cell: study.Cell, agent: str) -> tuple[Any, bool]:
    """``(act(obs, planning_env) -> action, sees_the_truth)``: the oracle is played at full notification."""
    from agent.nsgym import get_agent

    if agent == "oracle" and cell.spec in SLIP_GRIDS:
        from agent.nsgym import spec_for

        policy = exact_policy(cell, spec_for(cell.env_id).nsgym.max_steps)
        return (lambda obs, env: int(policy[min(env.t, len(policy) - 1)][int(obs["state"])])), False
    if agent == "oracle":
        ours = get_agent(cell.env_id, iterations=10 * int(cell.mcts["m"]), budget_ms=None)
        return ours.get_action, True
    if agent in ("ours", "ours-frozen"):
        return get_agent(cell.env_id, **({"freeze_after": 1} if agent == "ours-frozen" else {})).get_action, False
    if agent == "ours-iter":
        return get_agent(cell.env_id, iterations=int(cell.mcts["m"]), budget_ms=None).get_action, False
    if agent == "stale":
        q = study._stale_q_fn(cell)
        return (lambda obs, env: int(np.argmax(q(obs["state"], env)))), False
    return study.make_player(cell, agent), False


def play(args: tuple[str, str, str, int, int]) -> dict[str, Any]:
    """One row: ``episodes`` episodes of ``agent`` on ``cell`` at ``level``, in this (fresh) process."""
    name, agent, level, episodes, seed0 = args
    warnings.filterwarnings("ignore")
    cell = study.CELLS[name]
    act, truth = player(cell, agent)
    env = cell.build("full" if truth else level)
    returns, curves, cpu, wall = [], [], [], []
    for ep in range(episodes):
        seed = seed0 + ep
        np.random.seed(seed)
        random.seed(seed)
        obs, _ = env.reset(seed=seed)
        rewards, done = [], False
        while not done:
            planning = env.get_planning_env()
            c0, w0 = time.process_time(), time.perf_counter()
            action = act(obs, planning)
            cpu.append(time.process_time() - c0)
            wall.append((time.perf_counter() - w0) * 1e3)
            obs, reward, term, trunc, _ = env.step(action)
            rewards.append(float(getattr(reward, "reward", reward)))
            done = term or trunc
        returns.append(sum(rewards))
        curves.append(np.cumsum(rewards).tolist())
    r = np.asarray(returns)
    return {"cell": name, "agent": agent, "level": level, "episodes": episodes, "seeds": [seed0, seed0 + episodes - 1],
            "returns": returns, "mean": float(r.mean()), "se": float(r.std(ddof=1) / np.sqrt(len(r))),
            "curves": curves, "cpu_s": float(np.mean(cpu)), "wall_ms": float(np.mean(wall)),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0}


def cumulative(curves: list[list[float]], horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and s.e. of the cumulative reward at every step up to ``horizon`` (an ended episode keeps its return)."""
    m = np.array([(c + [c[-1]] * (horizon - len(c)))[:horizon] if c else [0.0] * horizon for c in curves])
    return m.mean(axis=0), m.std(axis=0, ddof=1) / np.sqrt(len(m))


def recovery(row: dict, oracle: dict) -> int | None:
    """The first step from which the row's mean cumulative reward stays at most 1 combined s.e. below the oracle's
    (None: it never does)."""
    horizon = max(len(c) for c in row["curves"] + oracle["curves"])
    a, sa = cumulative(row["curves"], horizon)
    b, sb = cumulative(oracle["curves"], horizon)
    close = a >= b - np.sqrt(sa ** 2 + sb ** 2) - 1e-12  # at the oracle's or above it, within 1 s.e.
    if not close[-1]:
        return None
    last_far = np.flatnonzero(~close)
    return int(last_far[-1] + 1) if last_far.size else 0


def tasks(cells: list[str], agents: list[str], episodes: int, seed0: int,
          search_episodes: int | None = None) -> list[tuple[str, str, str, int, int]]:
    """Every (cell, agent, level) row to play; NS-Gym's agents and the oracle play their rows once a level set.
    NS-Gym's searches (mcts, pamcts) play ``search_episodes`` episodes (None: ``episodes``)."""
    out = []
    for name in cells:
        for agent in agents:
            searches = agent in ("mcts", "pamcts")
            levels = ("full",) if agent in ("oracle", "stale", "ddqn") else ("full", "none") if searches else LEVELS
            n = search_episodes if searches and search_episodes is not None else episodes
            out += [(name, agent, level, n, seed0) for level in levels]
    return out


def criteria(rows: list[dict]) -> list[dict]:
    """Each row's regret and recovery time against its cell's oracle (flag rows of NS-Gym's agents: their none)."""
    oracles = {r["cell"]: r for r in rows if r["agent"] == "oracle"}
    out = []
    for r in rows:
        o = oracles.get(r["cell"])
        entry = {k: v for k, v in r.items() if k != "curves"}
        if o is not None and r["agent"] != "oracle":
            entry["regret"] = o["mean"] - r["mean"]
            entry["recovery"] = recovery(r, o)
        out.append(entry)
    return out


def merged(old: dict, rows: list[dict], cells: set[str], meta: dict) -> tuple[list[dict], dict]:
    """The stored (scored) rows of the cells not run now, before this run's, and the meta naming both commands."""
    kept = [r for r in old["rows"] if r["cell"] not in cells]
    meta = {**meta, "command": f"{old['meta']['command']}`, then for {', '.join(sorted(cells))} `{meta['command']}"}
    return kept + rows, meta


def report(rows: list[dict], meta: dict) -> str:
    """The markdown table: one line per cell, agent and level."""
    lines = [f"# NS-Gym: the competition's criteria\n\n`{meta['command']}`; {meta['episodes']} episodes a row, seeds "
             f"{meta['seed']} on; Python {meta['python']}, {meta['cpus']} CPUs. Return mean ± s.e.; regret: the "
             "oracle's mean return minus the row's; recovery: the first step from which the row's mean cumulative "
             "reward stays at most 1 s.e. below the oracle's (never: it does not); CPU s and wall ms a decision; peak "
             "MB: the resident memory of the row's process. The oracle: the exact schedule-aware policy on the "
             "slip grids, our agent at full notification and 10x NS-Gym's iterations elsewhere. stale: greedy on "
             "the stale Q alone, ddqn: NS-Gym's DDQN on its shipped network (one row each: they read nothing of the "
             "change). A return with (N ep) had N episodes, not the run's.\n",
             "| cell | agent | level | return | regret | recovery | CPU s / decision | wall ms | peak MB |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        regret = f"{r['regret']:.3f}" if "regret" in r else "—"
        rec = "—" if "recovery" not in r else ("never" if r["recovery"] is None else str(r["recovery"]))
        eps = f" ({r['episodes']} ep)" if r["episodes"] != meta["episodes"] else ""
        lines.append(f"| {r['cell']} | {r['agent']} | {r['level']} | {r['mean']:.3f} ± {r['se']:.3f}{eps} | {regret} | "
                     f"{rec} | {r['cpu_s']:.5f} | {r['wall_ms']:.2f} | {r['peak_mb']:.0f} |")
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    """Regret per cell and agent (full notification), one panel per cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = sorted({r["cell"] for r in rows})
    fig, axes = plt.subplots(1, len(cells), figsize=(3.2 * len(cells), 3.0), squeeze=False)
    for ax, cell in zip(axes[0], cells, strict=True):
        sel = [r for r in rows if r["cell"] == cell and r["level"] == "full" and "regret" in r]
        ax.bar([r["agent"] for r in sel], [r["regret"] for r in sel], yerr=[r["se"] for r in sel], color="C0")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_title(cell)
        ax.tick_params(axis="x", rotation=60, labelsize=8)
    axes[0][0].set_ylabel("regret against the oracle (full)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="lake,cart,bridge,acrobot,mountaincar",
                    help=f"comma-separated, from {', '.join(study.CELLS)}")
    ap.add_argument("--agents", default=",".join(AGENTS), help=f"comma-separated, from {', '.join(AGENTS)}")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--search-episodes", type=int, default=None,
                    help="episodes of NS-Gym's MCTS and PAMCTS rows (default: --episodes; the cliff's take 1.5 s a "
                         "decision)")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--merge", action="store_true",
                    help="keep the stored rows of the cells not run now (their command is kept in the report)")
    args = ap.parse_args()
    cells, agents = args.cells.split(","), args.agents.split(",")
    for value, known, what in ((cells, study.CELLS, "--cells"), (agents, AGENTS, "--agents")):
        bad = [v for v in value if v not in known]
        if bad:
            ap.error(f"{what}: unknown {bad[0]!r}; accepted: {', '.join(known)}")
    if args.episodes < 2 or (args.search_episodes is not None and args.search_episodes < 2):
        ap.error("--episodes and --search-episodes: at least 2 (a row reports an s.e.)")
    todo = tasks(cells, agents, args.episodes, args.seed, args.search_episodes)
    with multiprocessing.get_context("spawn").Pool(args.workers, maxtasksperchild=1) as pool:
        rows = []
        for row in pool.imap_unordered(play, todo):
            print(f"{row['cell']} {row['agent']} {row['level']}: {row['mean']:.3f} ± {row['se']:.3f}, "
                  f"{row['wall_ms']:.2f} ms, {row['peak_mb']:.0f} MB", flush=True)
            rows.append(row)
    order = {t[:3]: i for i, t in enumerate(todo)}
    rows.sort(key=lambda r: order[(r["cell"], r["agent"], r["level"])])
    meta = {"command": " ".join([".venv/bin/python benchmarks/nsgym.py", *sys.argv[1:]]), "episodes": args.episodes,
            "seed": args.seed, "python": platform.python_version(), "cpus": os.cpu_count()}
    scored = criteria(rows)
    stored = args.out / "nsgym_criteria.json"
    if args.merge and stored.exists():
        scored, meta = merged(json.loads(stored.read_text()), scored, set(cells), meta)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "nsgym_criteria.json").write_text(json.dumps({"meta": meta, "rows": scored}, indent=1) + "\n")
    (args.out / "nsgym_criteria.md").write_text(report(scored, meta))
    figure(scored, args.out / "figures" / "nsgym_criteria.png")
    print(report(scored, meta))


if __name__ == "__main__":
    main()
