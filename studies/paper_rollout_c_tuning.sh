#!/usr/bin/env bash
# UCB1 c of MCTS with the paper's rollout policies (`--rollout paper`), tuned on held-out episodes
# (seed 7, 100 each) over c in {1, 3, 10, 30}: Cliff p = 0.1 / 0.2 / 0.3 at 1000 iterations, FrozenLake
# p = 5/6 / 19/30 at 3000. One line per run: env c p mean stderr.
# Run: bash studies/paper_rollout_c_tuning.sh > results/paper_rollout_c_tuning.log
cd "$(dirname "$0")/.."
for c in 1 3 10 30; do
 for p in 0.1 0.2 0.3; do echo "cliff c=$c p=$p $(.venv/bin/pamcts evaluate --env cliffwalking --set p=$p --method mcts --iterations 1000 --episodes 100 --seed 7 --rollout paper --c $c --json 2>/dev/null | tail -1 | python3 -c 'import json,sys;d=json.load(sys.stdin);print(d["mean_return"],d["stderr"])')"; done
 for p in 5/6 19/30; do echo "fl c=$c p=$p $(.venv/bin/pamcts evaluate --env frozenlake --set p=$p --method mcts --iterations 3000 --episodes 100 --seed 7 --rollout paper --c $c --json 2>/dev/null | tail -1 | python3 -c 'import json,sys;d=json.load(sys.stdin);print(d["mean_return"],d["stderr"])')"; done
done
