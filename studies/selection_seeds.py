"""Is a sweep's selection quality more than the luck of one sweep seed? (docs/cli.md, α-selection)

For every tabular (setting, budget) pair of the figure grid below the table's budget (FrozenLake
25 / 100 / 500, Cliff 25 / 100 iterations: 23 pairs), α is swept at the evaluated budget with sweep
seeds 1, 2 and 3 (the reproduce grid used seed 0) by successive halving (8 episodes a round) and by
racing (z = 2, at most 256 episodes); the chosen α is then evaluated on the 100 evaluation episodes
of the grid (seed 0, as in ``results/table1.md``) and judged as the table judges it: within one
standard error of the best fixed α (0, 0.25, 0.5, 0.75, 1) of the grid, whose returns are read from
``results/episodes.csv``.
Run (from the repository root): ``.venv/bin/python studies/selection_seeds.py > results/selection_seeds.log``
(one core);
``--racing-only --max-episodes 1024 > results/selection_seeds_1024.log``: racing alone, up to 1024 episodes;
``--tables-only --seeds 0,1,2,3 --table-budgets > results/selection_seeds_tables.log``: α scored on
the tables (``score="tables"``, the default adaptive searches) with sweep seeds 0–3, on the 23 pairs
and on the 9 at the table's budgets (FrozenLake 3000, Cliff 1000 iterations).
"""

from __future__ import annotations

import argparse
import csv
import time
from collections import defaultdict
from pathlib import Path

from agent.alpha import DEFAULT_MAX_EPISODES, select_alpha
from agent.experiments.evaluate import EvalSpec, build_planner, evaluate, stale_q
from agent.experiments.grid import FULL, RACING_Z, SETTINGS, sweep_spec
from agent.experiments.stats import mean_se, overlap

PAIRS = [("frozenlake", it) for it in (25, 100, 500)] + [("cliffwalking", it) for it in (25, 100)]
TABLE_PAIRS = [("frozenlake", 3000), ("cliffwalking", 1000)]  # the table's budgets (--table-budgets)
SEEDS = (1, 2, 3)
FIXED = {0.0, 0.25, 0.5, 0.75, 1.0}


def fixed_returns(path: Path) -> dict[tuple[str, str, int, float], list[float]]:
    """Returns of the grid's fixed-α cells (uniform rollouts, mean backups) per (env, setting, it, α)."""
    out: dict[tuple[str, str, int, float], list[float]] = defaultdict(list)
    with path.open() as f:
        for r in csv.DictReader(f):
            if ("fig" in r["tags"].split("+") and r["alpha_auto"] == "False" and r["rollout"] == "uniform"
                    and r["backup"] == "mean" and r["env"] in ("frozenlake", "cliffwalking")):
                a = float(r["alpha"]) if r["method"] == "pamcts" else (0.0 if r["method"] == "mcts" else 1.0)
                its = ([int(r["iterations"])] if r["iterations"] else
                       [it for e, it in PAIRS + TABLE_PAIRS if e == r["env"]])
                for it in its:  # the DDQN (α = 1) has no budget: it is the α = 1 point of every budget
                    out[(r["env"], r["setting"], it, a)].append(float(r["return"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-episodes", type=int, default=DEFAULT_MAX_EPISODES, help="racing: episodes per α at most")
    ap.add_argument("--racing-only", action="store_true", help="skip the halving sweeps")
    ap.add_argument("--tables-only", action="store_true", help="only the sweep scored on the tables")
    ap.add_argument("--searches", type=int, help="tables: searches per cell (default: agent.alpha's)")
    ap.add_argument("--seeds", default=",".join(map(str, SEEDS)), help="sweep seeds (comma list)")
    ap.add_argument("--table-budgets", action="store_true",
                    help="also the table's budgets (FrozenLake 3000, Cliff 1000 iterations: 9 more pairs)")
    args = ap.parse_args()
    seeds = [int(x) for x in args.seeds.split(",")]
    fixed = fixed_returns(Path("results/episodes.csv"))
    evals: dict[tuple, tuple[float, float]] = {}
    rules = ([("racing", RACING_Z)] if args.racing_only else [("tables", None)] if args.tables_only
             else [("halving", None), ("racing", RACING_Z)])
    tally = {rule: [0, 0] for rule, _ in rules}
    pairs = PAIRS + (TABLE_PAIRS if args.table_budgets else [])
    for env, it in pairs:
        opts = FULL[env].sweep
        for label, sets in SETTINGS[env].items():
            assert all(len(fixed[(env, label, it, a)]) == 100 for a in FIXED), (env, label, it)
            best = max(((a, mean_se(fixed[(env, label, it, a)])) for a in FIXED), key=lambda x: x[1][0])
            line = [f"{env:12s} {label:8s} {it:4d} it  best fixed α={best[0]:<4g} {best[1][0]:.3f} ± {best[1][1]:.3f}"]
            search = build_planner(sweep_spec(EvalSpec(env=env, sets=sets, method="pamcts"))).search
            q = stale_q(env)
            for rule, racing in rules:
                picks = []
                for seed in seeds:
                    t0 = time.perf_counter()
                    res = select_alpha(search, q, grid=opts.grid, iterations=it, episodes=opts.episodes,
                                       horizon=opts.horizon, seed=seed, racing=racing,
                                       max_episodes=args.max_episodes, score="tables" if rule == "tables" else
                                       "episodes", searches=args.searches)
                    wall = time.perf_counter() - t0
                    key = (env, label, it, res.alpha)
                    if key not in evals:
                        r = evaluate(EvalSpec(env=env, sets=sets, method="pamcts", alpha=res.alpha, iterations=it,
                                              episodes=100, seed=0), workers=1, progress=False)
                        evals[key] = (r["mean_return"], r["stderr"])
                        if res.alpha in FIXED:  # the same episodes as the grid's cell: the same numbers
                            assert abs(evals[key][0] - mean_se(fixed[key])[0]) < 1e-9, key
                    m, se = evals[key]
                    ok = overlap((m, se), best[1])
                    tally[rule][0] += ok
                    tally[rule][1] += 1
                    picks.append(f"{res.alpha:g}→{m:.3f}{'' if ok else ' NO'} ({wall:.1f} s)")
                line.append(f"{rule}: " + ", ".join(picks))
            print(" | ".join(line), flush=True)
    for rule, (ok, n) in tally.items():
        print(f"{rule}: within 1 s.e. of the best fixed α in {ok} of {n} (pair, seed)")


if __name__ == "__main__":
    main()
