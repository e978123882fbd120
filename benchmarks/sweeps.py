"""α-sweep wall time (targets: ≤ 2 s FrozenLake / Cliff, ≤ 10 s CartPole, one core).

Run: ``.venv/bin/python benchmarks/sweeps.py [--env ENV ...] [--unshared] [--out results/sweep_times.json]``.
Every Table 1 setting is swept exactly as ``pamcts reproduce`` sweeps it for the PA-MCTS column (the same
search options, grid, iterations, episodes and horizon; seed 0), in this one process, one after the other.
``--unshared`` also times the sweep with a search for every decision of every α (the baseline that
:func:`agent.alpha.play_together` replaces) and checks that both choose the same α with the same scores.
``--racing Z`` times the racing sweep instead of successive halving and ``--score tables`` the sweep
scored exactly on the tabular model's tables (see :mod:`agent.alpha`),
``--iterations N`` sweeps at N iterations per decision instead of the grid's.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

from agent.alpha import DEFAULT_MAX_EPISODES, select_alpha
from agent.experiments.evaluate import EvalSpec, build_planner, stale_q
from agent.experiments.grid import FULL, PAPER_BASE, SETTINGS, sweep_spec

TARGET_S = {"cartpole": 10.0, "frozenlake": 2.0, "cliffwalking": 2.0}


def sweep_once(env: str, label: str, share: bool, racing: float | None = None, iterations: int | None = None,
               max_episodes: int = DEFAULT_MAX_EPISODES, score: str = "episodes", searches: int | None = None) -> dict:
    """One sweep of ``env``'s setting ``label`` with the reproduce grid's options; its timing and choice."""
    opts = replace(FULL[env].sweep, racing=racing, iterations=iterations or FULL[env].sweep.iterations,
                   max_episodes=max_episodes, score=score, searches=searches)
    spec = sweep_spec(EvalSpec(**{**PAPER_BASE, "env": env, "sets": SETTINGS[env][label], "method": "pamcts",
                                  "seed": 0}))
    search = build_planner(spec).search  # compiled and warmed up before the clock starts
    q = stale_q(env)
    t0 = time.perf_counter()
    res = select_alpha(search, q, grid=opts.grid, iterations=opts.iterations, episodes=opts.episodes,
                       horizon=opts.horizon, seed=0, share=share, racing=opts.racing, max_episodes=opts.max_episodes,
                       score=opts.score, searches=opts.searches, preset=spec.preset)
    wall = time.perf_counter() - t0
    return {"env": env, "setting": label, "shared": share, "alpha": res.alpha, "wall_s": wall,
            "iterations": opts.iterations, "episodes_per_round": opts.episodes, "horizon": opts.horizon,
            "racing": opts.racing, "score": res.score, "cells": res.cells, "episodes_max": max(res.episodes.values()),
            "searches": res.searches if share else None, "reused": res.shared if share else None,
            "scores": {str(a): s for a, s in res.scores.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", action="append", choices=sorted(TARGET_S), help="default: all three")
    ap.add_argument("--unshared", action="store_true", help="also time the unshared baseline")
    ap.add_argument("--racing", type=float, metavar="Z", help="time the racing sweep (paired z-tests) instead")
    ap.add_argument("--iterations", type=int, help="iterations per decision (default: the grid's)")
    ap.add_argument("--max-episodes", type=int, default=DEFAULT_MAX_EPISODES,
                    help="with --racing: episodes per α at most")
    ap.add_argument("--score", choices=("episodes", "tables"), default="episodes",
                    help="tables: time the sweep scored on the tabular model's tables (frozenlake, cliffwalking)")
    ap.add_argument("--searches", type=int, help="with --score tables: searches per cell (default: agent.alpha's)")
    ap.add_argument("--out", type=Path, default=None, help="write the rows as JSON here")
    args = ap.parse_args()
    rows = []
    for env in args.env or list(TARGET_S):
        for label in SETTINGS[env]:
            row = sweep_once(env, label, share=True, racing=args.racing, iterations=args.iterations,
                             max_episodes=args.max_episodes, score=args.score, searches=args.searches)
            if args.unshared:
                base = sweep_once(env, label, share=False, racing=args.racing, iterations=args.iterations,
                                  max_episodes=args.max_episodes, score=args.score, searches=args.searches)
                row["unshared_wall_s"] = base["wall_s"]
                row["same_choice"] = base["alpha"] == row["alpha"] and base["scores"] == row["scores"]
            row["target_s"] = TARGET_S[env]
            rows.append(row)
            extra = f"  unshared {row['unshared_wall_s']:6.2f} s  same: {row['same_choice']}" if args.unshared else ""
            print(f"{env:13s} {label:8s} α={row['alpha']:<5} {row['wall_s']:6.2f} s (target ≤ {TARGET_S[env]:g} s)"
                  f"  searches {row['searches']}, reused {row['reused']}{extra}", flush=True)
    worst = {env: max(r["wall_s"] for r in rows if r["env"] == env) for env in {r["env"] for r in rows}}
    print("slowest sweep per env:", {e: round(w, 2) for e, w in sorted(worst.items())},
          "— all within target" if all(w <= TARGET_S[e] for e, w in worst.items()) else "— NOT all within target")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
                                        "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
