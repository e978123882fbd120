"""An achievable MountainCar return at a changed force: the best bang-bang plan with at most three switches.

For each of ``--starts`` start positions (uniform on [-0.6, -0.4], velocity 0, as gymnasium's reset; drawn from
``--seed``) every plan "push one way, switch at t1, t2, t3" (switch times on a grid of ``--grid`` steps, both first
directions) is simulated with gymnasium's MountainCar-v0 dynamics at ``--force``, all plans at once with numpy;
the shortest time to the goal is an achievable return (the optimum is at least as high). It bounds what a
planner on the true model can gain over the stale DQN (docs/defaults.md, "Compiled models"):

    .venv/bin/python studies/mountaincar_bound.py --force 0.0015 --starts 30 --seed 4242
"""

from __future__ import annotations

import argparse

import numpy as np

GRAVITY, MAX_SPEED, LIMIT = 0.0025, 0.07, 200


def best_plan(x0: float, force: float, grid: int) -> int:
    """The fewest steps to the goal over the bang-bang plans from position ``x0`` (``LIMIT`` if none reaches it)."""
    ts = np.arange(0, LIMIT + 1, grid)
    t1, t2, t3 = (a.ravel() for a in np.meshgrid(ts, ts, ts, indexing="ij"))
    keep = (t1 <= t2) & (t2 <= t3)
    t1, t2, t3 = t1[keep], t2[keep], t3[keep]
    best = LIMIT
    for first in (0, 2):
        p, v = np.full(t1.shape, x0), np.zeros(t1.shape)
        done = np.full(t1.shape, LIMIT)
        alive = np.ones(t1.shape, bool)
        for t in range(LIMIT):
            switches = (t >= t1).astype(int) + (t >= t2) + (t >= t3)
            a = np.where(switches % 2 == 0, first, 2 - first)
            v = np.clip(v + (a - 1) * force - np.cos(3 * p) * GRAVITY, -MAX_SPEED, MAX_SPEED)
            p = np.clip(p + v, -1.2, 0.6)
            v = np.where((p == -1.2) & (v < 0), 0.0, v)
            hit = alive & (p >= 0.5) & (v >= 0)
            done[hit], alive = t + 1, alive & ~hit
        best = min(best, int(done.min()))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--force", type=float, default=0.0015)
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--seed", type=int, default=4242)
    ap.add_argument("--grid", type=int, default=2, help="switch-time grid, steps")
    args = ap.parse_args()
    starts = np.random.default_rng(args.seed).uniform(-0.6, -0.4, args.starts)
    returns = np.array([-best_plan(x, args.force, args.grid) for x in starts], float)
    se = returns.std(ddof=1) / np.sqrt(len(returns))
    print(f"force {args.force}: best bang-bang plan {returns.mean():.2f} ± {se:.2f} over {len(returns)} starts")


if __name__ == "__main__":
    main()
