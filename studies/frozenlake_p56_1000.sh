#!/usr/bin/env bash
# FrozenLake p = 5/6 on 1000 evaluation episodes (seed 0: the table's 100 and 900 more), to tell the
# methods' expected returns apart (100 Bernoulli episodes have a standard error of ~0.04). Output:
# results/frozenlake_p56_1000.log, one line per run: label alpha mean stderr.
# Run: bash studies/frozenlake_p56_1000.sh > results/frozenlake_p56_1000.log
set -euo pipefail
cd "$(dirname "$0")/.."
run() {  # label, evaluate arguments...
  local label=$1; shift
  .venv/bin/pamcts evaluate --env frozenlake --set p=5/6 --episodes 1000 --seed 0 --workers 1 --json "$@" \
    2>/dev/null | tail -1 | python3 -c '
import json, sys
d = json.load(sys.stdin)
print(sys.argv[1], d["alpha"], round(d["mean_return"], 4), round(d["stderr"], 4))' "$label"
}
run "DDQN" --method dqn
run "PA-MCTS-3000-table" --method pamcts --alpha auto --iterations 3000
run "MCTS-3000" --method mcts --iterations 3000
run "MCTS-3000-gamma1" --method mcts --iterations 3000 --gamma 1
run "PA-MCTS-3000-paper-rollouts" --method pamcts --alpha auto --iterations 3000 --sweep-iterations 3000 \
  --sweep-episodes 32 --rollout paper --c 3 --gamma 1
run "PA-MCTS-100-bellman" --method pamcts --alpha auto --iterations 100 --backup bellman --gamma 1
run "PA-MCTS-100-bellman-reuse" --method pamcts --alpha auto --iterations 100 --backup bellman --gamma 1 --reuse
