"""The daemon's CartPole α sweep over many changes and seeds: the choices of the margin score and their time.

For each setting and seed it runs the sweep the agent daemon runs on a change (α ∈ {0, 0.1, …, 1}, 25
iterations a decision, 4 episodes a round with halving, horizon 100) with the ``margin`` score (the
default) and with the paper's ``episodes`` score, on one core, and records the chosen α, whether every
α tied, and the sweep's CPU time. Writes ``results/margin_sweeps.json`` and prints a table.

Run from the repository root::

    .venv/bin/python studies/margin_sweeps.py --seeds 5
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import agent
from agent.policies.stale import stale_q

SETTINGS = [{"gravity": g} for g in ("9.8", "15", "20", "30", "50", "500")] + [
    {"masspole": m} for m in ("1.0", "1.5")]
GRID = tuple(round(0.1 * i, 1) for i in range(11))


def sweep(sets: dict[str, str], seed: int, score: str) -> dict:
    params = agent.make_params("cartpole", sets)
    search = agent.make_search("cartpole", params)
    search.warm_up()
    t0 = time.process_time()
    res = agent.select_alpha(search, stale_q("cartpole", params=params), grid=GRID, iterations=25, episodes=4,
                             horizon=100, seed=seed, score=score)
    return {"alpha": res.alpha, "cpu_s": time.process_time() - t0, "wall_s": res.wall_s,
            "tied": len({round(s, 9) for s in res.scores.values()}) == 1}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="results/margin_sweeps.json")
    args = ap.parse_args()
    rows = []
    for sets in SETTINGS:
        for seed in range(args.seeds):
            for score in ("margin", "episodes"):
                r = {"set": sets, "seed": seed, "score": score, **sweep(sets, seed, score)}
                rows.append(r)
        mine = [r for r in rows if r["set"] == sets and r["score"] == "margin"]
        paper = [r for r in rows if r["set"] == sets and r["score"] == "episodes"]
        print(f"{sets}: margin α {[r['alpha'] for r in mine]} (max {max(r['cpu_s'] for r in mine):.2f} CPU s); "
              f"episodes α {[r['alpha'] for r in paper]}, all tied in {sum(r['tied'] for r in paper)} of "
              f"{len(paper)}", flush=True)
    Path(args.out).write_text(json.dumps({"rows": rows, "command": " ".join(["python", *sys.argv])}, indent=1) + "\n")


if __name__ == "__main__":
    main()
