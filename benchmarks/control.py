"""Acrobot and MountainCar (compiled models): the defaults against the stale DQN alone and plain MCTS.

For every cell (a change the stale DQN was not trained for, a held-out one, and the unchanged env) it plays
``--episodes`` episodes of: ``dqn`` (greedy on the shipped stale DQN, α = 1), ``mcts`` (the search alone
without the stale Q: uniform rollouts to the search depth), ``default`` (``pamcts evaluate`` with no flags
but the budget: the α sweep of the preset, then PA-MCTS with the stale Q at the leaves) and ``default-10x``
(the same at 10x the iterations). Each row: mean return ± s.e., the α used, decision time.

    .venv/bin/python benchmarks/control.py --out results            # results/control.md + control.json
    .venv/bin/python benchmarks/control.py --episodes 5 --quick     # a smoke run (one cell per env)
    .venv/bin/python benchmarks/control.py --speed --out results    # results/control_speed.json only

``--speed``: model steps per second inside the compiled search (plain MCTS: uniform rollouts to the search
depth) and the default decision's time at 100 iterations (the preset's search with the stale Q), the best of
5 timings of 200 searches each, and the first ``warm_up`` (numba's compile) of each env in this process.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from agent.envs import get as get_env
from agent.experiments.evaluate import EvalSpec, evaluate, with_swept_alpha

CELLS = (
    ("acrobot", "link masses x2", {"link_mass_1": "2", "link_mass_2": "2"}),
    ("acrobot", "held out: link_length_1 x1.4, link_moi x0.7", {"link_length_1": "1.4", "link_moi": "0.7"}),
    ("acrobot", "unchanged", {}),
    ("mountaincar", "force x0.6", {"force": "0.0006"}),
    ("mountaincar", "force x1.5", {"force": "0.0015"}),
    ("mountaincar", "held out: gravity x1.2", {"gravity": "0.003"}),
    ("mountaincar", "unchanged", {}),
)
METHODS = ("dqn", "mcts", "default", "default-10x")


def run_cell(env: str, sets: dict, method: str, episodes: int, iterations: int, seed: int, workers: int) -> dict:
    """One method on one cell: the evaluate result (the default's α swept first, as the CLI does)."""
    its = iterations * 10 if method == "default-10x" else iterations
    spec = EvalSpec(env=env, sets=sets, method=method if method in ("dqn", "mcts") else "pamcts", iterations=its,
                    episodes=episodes, seed=seed)
    start = time.perf_counter()
    spec, sweep = with_swept_alpha(spec)
    sweep_s = time.perf_counter() - start
    out = evaluate(replace(spec), workers=workers, progress=False)
    return {"env": env, "sets": sets, "method": method, "iterations": its, "alpha": spec.effective_alpha,
            "sweep_s": round(sweep_s, 2) if sweep is not None else None, "mean": out["mean_return"],
            "se": out["stderr"], "episodes": out["episodes"], "decision_ms": out.get("mean_decision_ms")}


def speed(repeats: int = 5, searches: int = 200) -> dict:
    """Model steps/s of the compiled search without the stale Q, and the default decision's ms at 100 iterations."""
    import numpy as np

    from agent.pamcts import Planner
    from agent.policies.stale import stale_q
    from agent.search.types import Budget

    out = {}
    for env in ("acrobot", "mountaincar"):
        spec = get_env(env)
        plain = spec.make_search()
        t0 = time.perf_counter()
        plain.warm_up()
        compile_s = time.perf_counter() - t0
        states = [plain.model.initial(np.random.default_rng(i)) for i in range(searches)]
        rates, ms = [], []
        planner = Planner(spec.make_search(), stale_q(env, "dqn"), 0.75)
        for _ in range(repeats):
            t0, steps = time.perf_counter(), 0
            for i, s in enumerate(states):
                steps += plain.search(s, 0, Budget(iterations=100), seed=i).model_steps
            rates.append(steps / (time.perf_counter() - t0))
            t0 = time.perf_counter()
            for i, s in enumerate(states):
                planner.decide(s, 0, Budget(iterations=100), seed=i)
            ms.append((time.perf_counter() - t0) / searches * 1e3)
        out[env] = {"model_steps_per_s": round(max(rates)), "decision_ms_100_iterations": round(min(ms), 3),
                    "first_warm_up_s": round(compile_s, 2), "repeats": repeats, "searches": searches}
        print(env, out[env], flush=True)
    return out


def table(rows: list[dict], seed: int, episodes: int, iterations: int, name: str = "control") -> str:
    lines = ["# Acrobot and MountainCar: the defaults against the stale DQN and plain MCTS\n",
             f"`.venv/bin/python benchmarks/control.py --seed {seed} --episodes {episodes} --iterations {iterations}"
             f" --out results{'' if name == 'control' else ' --name ' + name}`; return mean ± s.e. over the episodes"
             " (seeds from --seed); α: the one played "
             "(default: chosen by the preset's sweep); decision time mean ms.\n",
             "| env | cell | method | iterations | α | return | decision ms |", "|---|---|---|---|---|---|---|"]
    for r in rows:
        ms = "" if r["decision_ms"] is None else f"{r['decision_ms']:.2f}"
        lines.append(f"| {r['env']} | {r['cell']} | {r['method']} | {r['iterations']} | {r['alpha']:g} | "
                     f"{r['mean']:.1f} ± {r['se']:.1f} | {ms} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="the first cell of each env only")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--out", type=Path, default=None, help="folder for NAME.md and NAME.json")
    ap.add_argument("--name", default="control", help="the result files' stem (default control)")
    ap.add_argument("--speed", action="store_true", help="measure steps/s and decision ms only")
    args = ap.parse_args()
    if args.speed:
        result = speed()
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "control_speed.json").write_text(json.dumps(result, indent=1) + "\n")
        return
    cells = [c for i, c in enumerate(CELLS) if not args.quick or i in (0, 3)]
    rows = []
    for env, cell, sets in cells:
        for method in args.methods.split(","):
            row = run_cell(env, sets, method, args.episodes, args.iterations, args.seed, args.workers)
            row["cell"] = cell
            rows.append(row)
            print(f"{env:12s} {cell:45s} {method:12s} α={row['alpha']:<5g} {row['mean']:8.1f} ± {row['se']:5.1f}",
                  flush=True)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"{args.name}.json").write_text(json.dumps(rows, indent=1) + "\n")
        (args.out / f"{args.name}.md").write_text(table(rows, args.seed, args.episodes, args.iterations, args.name))


if __name__ == "__main__":
    main()
