"""Continuous-action PA-MCTS on Pendulum: the stale SAC policy alone against the search and the mix, on changes the
policy was not trained for.

Each cell is Pendulum-v1 (the compiled model, :mod:`agent.models.pendulum`) with params changed from the ones the
shipped SAC (``agent/checkpoints/sac_pendulum.npz``, trained on the unchanged env) learned on; the model the search
plans on has the true params. Methods: ``policy`` (the SAC's mean action, the stale policy alone), ``alpha=A``
(:class:`agent.search.continuous.ContinuousPAMCTS` at α = A: 1 the critic's argmax over the candidates, 0 the search
alone) at ``--iterations`` candidates a decision, and ``alpha=A x10`` at 10 times them. ``--episodes`` episodes of
200 steps a row from seeds ``--seed`` on (the same start states in every row); return mean ± s.e., decision ms
mean, and model steps a second in the search.

    .venv/bin/python benchmarks/continuous.py --seed 9001 --episodes 30 --out results
"""

from __future__ import annotations

import argparse
import functools
import json
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CELLS = {"unchanged": {}, "mass x2": {"m": 2.0}, "length x1.5": {"l": 1.5}, "held out: gravity x1.3": {"g": 13.0}}
ALPHAS = (1.0, 0.75, 0.5, 0.25, 0.0)


@functools.cache
def stale_policy() -> Any:
    """The shipped stale SAC (read once a process)."""
    from agent.policies.sb3 import load_policy

    return load_policy(ROOT / "agent" / "checkpoints" / "sac_pendulum.npz")


def episode(cell: str, method: str, alpha: float | None, iterations: int, seed: int, depth: int) -> dict[str, Any]:
    """One 200-step episode of ``method`` on ``cell`` from ``seed``'s start state."""
    from agent.models import pendulum as P
    from agent.search.continuous import ContinuousConfig, ContinuousPAMCTS
    from agent.search.types import Budget

    policy = stale_policy()
    fp = P.PendulumParams(**CELLS[cell]).as_array()
    agent = None if alpha is None else ContinuousPAMCTS(P.step, P.observe, fp, policy, alpha, ContinuousConfig(depth))
    s, out, obs = P.initial(np.random.default_rng(seed)), np.empty(2), np.empty(3)
    total, ms, steps, search_s = 0.0, [], 0, 0.0
    for t in range(P.MAX_STEPS):
        if agent is None:
            P.observe(s, obs)
            action = policy.mean_action(obs)
        else:
            d = agent.decide(s, Budget(iterations=iterations), seed=seed * 1000 + t)
            action, steps, search_s = d.action, steps + d.model_steps, search_s + d.ms / 1e3
            ms.append(d.ms)
        total += P.step(fp, s, action, out)
        s = out.copy()
    return {"return": total, "ms": float(np.mean(ms)) if ms else 0.0, "steps_per_s": steps / search_s if ms else 0.0}


def row(args: tuple[str, str, float | None, int, int, int, int]) -> dict[str, Any]:
    """One row: ``episodes`` episodes of one method on one cell."""
    cell, method, alpha, iterations, episodes, seed0, depth = args
    eps = [episode(cell, method, alpha, iterations, seed0 + k, depth) for k in range(episodes)]
    r = np.array([e["return"] for e in eps])
    return {"cell": cell, "method": method, "alpha": alpha, "iterations": iterations if alpha is not None else 0,
            "episodes": episodes, "seeds": [seed0, seed0 + episodes - 1], "returns": r.tolist(),
            "mean": float(r.mean()), "se": float(r.std(ddof=1) / np.sqrt(len(r))),
            "ms": float(np.mean([e["ms"] for e in eps])),
            "steps_per_s": float(np.mean([e["steps_per_s"] for e in eps]))}


def paired(rows: list[dict]) -> None:
    """Each row's gain over the stale policy on the same start states: ``vs_policy`` mean and paired s.e."""
    base = {r["cell"]: np.array(r["returns"]) for r in rows if r["method"] == "policy"}
    for r in rows:
        d = np.array(r["returns"]) - base[r["cell"]]
        r["vs_policy"], r["vs_policy_se"] = float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))


def report(rows: list[dict], meta: dict) -> str:
    """The markdown table."""
    lines = [f"# Continuous actions: PA-MCTS on Pendulum against the stale SAC\n\n`{meta['command']}`; "
             f"{meta['episodes']} episodes of 200 steps a row, seeds {meta['seed']} on (the same start states in every "
             f"row); rollouts of {meta['depth']} steps; Python {meta['python']}, {meta['cpus']} CPUs. Return mean ± "
             "s.e.; vs policy: the mean gain over the stale policy on the same start states ± its paired s.e.; ms: a "
             "decision, mean; steps/s: model steps a second of search.\n",
             "| cell | method | candidates | return | vs policy | decision ms | steps/s |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['cell']} | {r['method']} | {r['iterations']} | {r['mean']:.1f} ± {r['se']:.1f} | "
                     f"{r['vs_policy']:+.1f} ± {r['vs_policy_se']:.1f} | {r['ms']:.2f} | {r['steps_per_s']:,.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--seed", type=int, default=9001)
    ap.add_argument("--iterations", type=int, default=100, help="candidates a decision")
    ap.add_argument("--depth", type=int, default=10, help="steps of a candidate's rollout")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results"))
    args = ap.parse_args()
    if args.episodes < 2 or args.iterations < 1 or args.depth < 1:
        ap.error("--episodes: at least 2; --iterations, --depth: at least 1")
    todo = [(cell, "policy", None, 0, args.episodes, args.seed, args.depth) for cell in CELLS]
    todo += [(cell, f"alpha={a:g}", a, args.iterations, args.episodes, args.seed, args.depth)
             for cell in CELLS for a in ALPHAS]
    todo += [(cell, f"alpha={a:g} x10", a, 10 * args.iterations, args.episodes, args.seed, args.depth)
             for cell in CELLS for a in (0.5, 0.0)]
    start = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        rows = pool.map(row, todo)
    paired(rows)
    for r in rows:
        print(f"{r['cell']:24s} {r['method']:14s} {r['mean']:8.1f} ± {r['se']:5.1f}  vs policy {r['vs_policy']:+7.1f} "
              f"± {r['vs_policy_se']:4.1f}  {r['ms']:.2f} ms", flush=True)
    meta = {"command": " ".join([".venv/bin/python benchmarks/continuous.py", *sys.argv[1:]]),
            "episodes": args.episodes, "seed": args.seed, "depth": args.depth, "python": platform.python_version(),
            "cpus": os.cpu_count(), "wall_s": round(time.time() - start, 1)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "continuous.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    (args.out / "continuous.md").write_text(report(rows, meta))
    print(report(rows, meta))


if __name__ == "__main__":
    main()
