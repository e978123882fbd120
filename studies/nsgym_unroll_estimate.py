"""Under estimation (no notification), does planning on the unrolled trend beat one-step anticipation?

The NS-Gym agent's ``unroll`` default rests on it (docs/nsgym.md, Anticipation): on the stand-in of NS-Gym's
drifting FrozenLake 4x4 (``nsgym_drift.DriftingLake``, p falling by ``k`` every step, the planning env holding
the initial p), the agent with ``unroll=False`` (the params one step ahead of its drift estimate) and with
``unroll=True`` (every future step's tables along the estimated trend) play the same episodes (paired seeds,
held out from the ones nsgym_drift.py reports), 100 iterations a decision.

    .venv/bin/python studies/nsgym_unroll_estimate.py --episodes 1000 --out results/nsgym_unroll_estimate.json
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np
from nsgym_drift import DriftingLake  # studies/nsgym_drift.py


def returns(k: float, unroll: bool, episodes: int, seed0: int) -> list[float]:
    """The episode returns of the agent on the drift ``k`` under estimation."""
    from agent.nsgym import get_agent

    agent = get_agent("FrozenLake-v1", iterations=100, budget_ms=None, unroll=unroll)
    env = DriftingLake("none", k)
    out = []
    for ep in range(episodes):
        obs, done, total = env.reset(seed0 + ep), False, 0.0
        while not done:
            obs, reward, end, cut = env.step(agent.get_action(obs, env.get_planning_env()))
            total, done = total + reward, end or cut
        out.append(total)
    return out


def mean_se(x: np.ndarray) -> tuple[float, float]:
    return float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=5000, help="first episode seed (default 5000: held out)")
    ap.add_argument("--out", type=Path, default=Path("results/nsgym_unroll_estimate.json"))
    args = ap.parse_args(argv)
    if args.episodes < 2:
        print("error: --episodes must be >= 2", file=sys.stderr)
        return 2
    warnings.filterwarnings("ignore")
    rows = []
    for k in (0.025, 0.05):
        plain = np.asarray(returns(k, False, args.episodes, args.seed))
        unrolled = np.asarray(returns(k, True, args.episodes, args.seed))
        (m0, s0), (m1, s1), (d, sd) = mean_se(plain), mean_se(unrolled), mean_se(unrolled - plain)
        rows.append({"k": k, "anticipate_1": [m0, s0], "unrolled": [m1, s1], "paired_difference": [d, sd]})
        print(json.dumps(rows[-1]), flush=True)
    command = "studies/nsgym_unroll_estimate.py " + " ".join(argv if argv is not None else sys.argv[1:])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    record = {"study": __doc__.splitlines()[0], "command": command, "episodes": args.episodes,
              "seeds": [args.seed, args.seed + args.episodes - 1], "rows": rows}
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
