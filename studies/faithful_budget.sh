#!/usr/bin/env bash
# The budget the paper's search (UCT, averaged uniform-rollout returns, the table's c and sharing) needs
# to reach 97 % of the exact optimum where 3000 (FrozenLake) / 1000 (Cliff) iterations do not: MCTS,
# i.e. PA-MCTS at α = 0, at 10k, 30k and 100k iterations per decision (ITERATIONS="..." to choose) on the
# evaluation episodes (seed 0, 100). Output: one line per run (env setting iterations mean stderr optimum %
# wall_s), appended to results/faithful_budget.log by `studies/faithful_budget.sh >> results/faithful_budget.log`.
# ONLY=frozenlake|cliffwalking runs one environment.
set -euo pipefail
cd "$(dirname "$0")/.."
run() {  # env setting iterations
  .venv/bin/pamcts evaluate --env "$1" --set "p=$2" --method mcts --iterations "$3" --episodes 100 --seed 0 \
    --workers 1 --json 2>/dev/null | tail -1 | python3 -c '
import json, sys
d = json.load(sys.stdin)
m, o = d["mean_return"], d["optimal_value"]
print(sys.argv[1], sys.argv[2], d["iterations"], round(m, 4), round(d["stderr"], 4), round(o, 4), f"{m / o:.1%}",
      round(d["wall_s"], 1))' "$1" "p=$2"
}
only=${ONLY:-all}  # frozenlake, cliffwalking or all: two invocations can share the work between two cores
for it in ${ITERATIONS:-10000 30000 100000}; do
  if [[ $only != cliffwalking ]]; then for p in 5/6 19/30; do run frozenlake "$p" "$it"; done; fi
  if [[ $only != frozenlake ]]; then for p in 0.1 0.2 0.3; do run cliffwalking "$p" "$it"; done; fi
done
