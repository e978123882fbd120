"""The default α sweep over several sweep seeds: the α it picks, its ties, and sweep and decision time by map size.

    .venv/bin/python benchmarks/sweep_stability.py [--seed S] [--sweeps 5] [--out results/sweep_stability.json]

For each cell (gymnasium's 4x4 and 8x8 maps and random 16x16, 32x32 and 64x64 maps of ``--seed``, 400 steps on
the large ones; two slips each) the default sweep of ``pamcts evaluate --alpha auto`` runs with ``--sweeps``
seeds. Prints the α picked by each seed, how many grid steps apart they lie, whether it was a tie, the sweep's
wall time (and with the search and stale Q built for it), and the mean time of a 100-iteration default
decision, and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from agent.alpha import DEFAULT_GRID
from agent.envs.builtin import NAMED_MAPS
from agent.experiments.evaluate import EvalSpec, evaluate, sweep_alpha


def cells(seed: int) -> list[tuple[str, dict[str, str], int]]:
    from gymnasium.envs.toy_text.frozen_lake import generate_random_map

    rng = np.random.default_rng(seed)
    maps = [("4x4", "/".join(NAMED_MAPS["4x4"]), 100), ("8x8", "/".join(NAMED_MAPS["8x8"]), 200)]
    for n in (16, 32, 64):
        maps.append((f"random {n}x{n}", "/".join(generate_random_map(n, seed=int(rng.integers(2**31)))), 400))
    return [(f"{label}, p = {p}", {"map": m, "p": p}, limit) for label, m, limit in maps for p in ("1/3", "0.8")]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=77)
    ap.add_argument("--sweeps", type=int, default=5)
    ap.add_argument("--out", default="results/sweep_stability.json")
    args = ap.parse_args()
    step = DEFAULT_GRID[1] - DEFAULT_GRID[0]
    rows = []
    for name, sets, limit in cells(args.seed):
        picks, ties, secs = [], [], []
        built = []
        for k in range(args.sweeps):
            t0 = time.perf_counter()
            res = sweep_alpha(EvalSpec("frozenlake", sets, max_steps=limit, iterations=100, seed=1000 + k))
            built.append(time.perf_counter() - t0)
            picks.append(res.alpha)
            ties.append(res.tie)
            secs.append(res.wall_s)
        t0 = time.perf_counter()
        ev = evaluate(EvalSpec("frozenlake", sets, method="mcts", max_steps=limit, iterations=100, episodes=5,
                               seed=args.seed), workers=1, progress=False)
        row = {"cell": name, "max_steps": limit, "n_cells": len(sets["map"].split("/")) ** 2, "alphas": picks,
               "spread_steps": round((max(picks) - min(picks)) / step, 6), "ties": ties,
               "sweep_s_mean": float(np.mean(secs)), "sweep_s_max": float(np.max(secs)), "score": res.score,
               "with_build_s_mean": float(np.mean(built[1:] or built)),
               "decision_ms": ev["mean_decision_ms"], "eval_s": time.perf_counter() - t0}
        rows.append(row)
        print(f"{name:>24} ({limit} steps): α {picks} ({row['spread_steps']:.0f} grid steps apart), ties {ties}, "
              f"sweep {row['sweep_s_mean']:.2f} s (max {row['sweep_s_max']:.2f}), decision "
              f"{row['decision_ms']:.3f} ms; with the search built {row['with_build_s_mean']:.2f} s", flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"seed": args.seed, "sweeps": args.sweeps, "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
