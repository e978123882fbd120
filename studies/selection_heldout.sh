#!/usr/bin/env bash
# The two (setting, budget) pairs where racing's chosen α missed the best fixed α in
# results/selection_seeds*.log, judged again on 1000 held-out evaluation episodes (seed 7) instead
# of the grid's 100: FrozenLake p = 19/30 and Cliff p = 0.3, both at 100 iterations per decision.
# Run: bash studies/selection_heldout.sh > results/selection_heldout.log   (one core, ~30 s)
set -euo pipefail
cd "$(dirname "$0")/.."
py=.venv/bin/python
run() {  # env, setting, α
  .venv/bin/pamcts evaluate --env "$1" --set "$2" --method pamcts --alpha "$3" --iterations 100 \
    --episodes 1000 --seed 7 --workers 1 --json 2>/dev/null | tail -1 | $py -c "
import json, sys
d = json.loads(sys.stdin.read())
print(f\"$1 $2 α=$3 100 it, 1000 episodes (seed 7): {d['mean_return']:.4f} ± {d['stderr']:.4f}\")"
}
for a in 0.3 0.75 1; do run frozenlake p=19/30 $a; done
for a in 0.1 0.25 0.45 1; do run cliffwalking p=0.3 $a; done
