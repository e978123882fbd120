"""More budget on CartPole: the default at its 300 iterations, at 10x, and under a 20 ms budget without the cap.

    .venv/bin/python studies/cartpole_budget.py [--settings gravity=50,gravity=500] [--alpha 0.9,0.7]
        [--episodes 6] [--seed 3] [--workers 2] [--out results/cartpole_budget.json]

For each Table 1 setting where the α the sweep picks is below 1 (the search matters only there), PA-MCTS is
played at that α with 300 iterations a decision (the preset's cap and Table 1's count), 3,000, and a 20 ms
budget with no cap (``iteration_cap=0``), the same episode seeds for each. Prints steps held (mean ± s.e.)
and the mean iterations and ms of a decision, and writes them as JSON: the numbers behind the cap in
docs/defaults.md.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from agent.experiments.backends import make_backend
from agent.experiments.evaluate import EvalSpec, evaluate

#: The budgets compared: EvalSpec options over the setting's.
BUDGETS = {"300 iterations": {"iterations": 300}, "3,000 iterations": {"iterations": 3000},
           "20 ms, no cap": {"budget_ms": 20.0, "iteration_cap": 0}}


def run_one(task: tuple[str, str, float, str, int, int]) -> dict[str, Any]:
    """One (setting, budget) of the check: its episodes' steps held, iterations and ms a decision."""
    key, value, alpha, budget, episodes, seed = task
    spec = EvalSpec(env="cartpole", sets={key: value}, alpha=alpha, episodes=episodes, seed=seed, **BUDGETS[budget])
    t0 = time.perf_counter()
    r = evaluate(spec, workers=1, progress=False)
    return {"set": {key: value}, "alpha": alpha, "budget": budget, "episodes": episodes, "seed": seed,
            "mean": r["mean_return"], "stderr": r["stderr"], "returns": r["returns"],
            "iterations": round(r["mean_iterations"]), "decision_ms": round(r["mean_decision_ms"], 2),
            "wall_s": time.perf_counter() - t0}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default="gravity=50,gravity=500", help="comma list of KEY=VALUE")
    ap.add_argument("--alpha", default="0.9,0.7", help="the α of each setting (the margin sweep's, "
                                                       "results/margin_sweeps.json)")
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--out", default="results/cartpole_budget.json")
    args = ap.parse_args()
    settings = [s.split("=", 1) for s in args.settings.split(",")]
    alphas = [float(a) for a in args.alpha.split(",")]
    if len(alphas) != len(settings):
        raise SystemExit("--alpha: one α per setting")
    tasks = [(k, v, a, b, args.episodes, args.seed) for (k, v), a in zip(settings, alphas, strict=True)
             for b in BUDGETS]
    be = make_backend("local", max(1, min(args.workers, len(tasks))))
    rows = []
    try:
        for _, row in be.map_unordered(run_one, tasks):
            rows.append(row)
            print(f"{row['set']} α {row['alpha']}, {row['budget']}: {row['mean']:.1f} ± {row['stderr']:.1f} steps "
                  f"({row['episodes']} ep), {row['iterations']} it, {row['decision_ms']} ms", flush=True)
    finally:
        be.close()
    rows.sort(key=lambda r: (json.dumps(r["set"]), list(BUDGETS).index(r["budget"])))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps({"command": "studies/cartpole_budget.py", "args": vars(args),
                                          "rows": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
