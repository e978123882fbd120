"""The compiled models' search settings side by side (docs/defaults.md, "Compiled models").

Plays ``--episodes`` episodes in the env's world (gymnasium's own env) on the params ``--set`` gives, with the
spec's search config changed by each JSON object of ``--configs`` and a fixed α (``-1``: no stale Q at all,
plain MCTS), at ``--iterations`` per decision; episode seeds ``--seed``, ``--seed`` + 1, …. Prints each row's
return mean ± s.e. and decision ms. The rows in docs/defaults.md were made with seed 1000, e.g.

    .venv/bin/python studies/compiled_search.py --env acrobot --set link_mass_1=2 --set link_mass_2=2 \\
        --configs '[[{"tree_depth": 3}, 0.75], [{}, 0.75]]' --episodes 16 --iterations 1000

(the rows measured before the shipped stale DQNs were trained used earlier checkpoints, not shipped).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from agent.envs import get
from agent.pamcts import Planner
from agent.policies.stale import stale_q
from agent.search.types import Budget


def play(env: str, sets: dict[str, str], changes: dict, alpha: float, episodes: int, iterations: int,
         seed: int) -> tuple[list[float], float]:
    """Returns of ``episodes`` episodes and the mean decision ms."""
    spec = get(env)
    params = spec.make_params(sets)
    search = spec.search_on(spec.make_model(params), dataclasses.replace(spec.search_config, **changes))
    search.warm_up()
    q = stale_q(env, "dqn", None, params) if alpha >= 0 else None
    planner = Planner(search, q, max(alpha, 0.0))
    world = spec.make_world(params)
    returns, decisions, t0 = [], 0, time.perf_counter()
    for ep in range(episodes):
        world.reset(seed + ep)
        total, t = 0.0, 0
        while True:
            d = planner.decide(world.model_state(), t, Budget(iterations=iterations), seed=(seed + ep) * 1000 + t)
            _, r, term, trunc = world.step(d.action)
            total, t, decisions = total + r, t + 1, decisions + 1
            if term or trunc:
                break
        returns.append(total)
    return returns, (time.perf_counter() - t0) / decisions * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="acrobot")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--configs", default='[[{}, 0.75]]', help="JSON list of [search config changes, alpha]")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1000)
    args = ap.parse_args()
    sets = dict(kv.split("=", 1) for kv in args.set)
    for changes, alpha in json.loads(args.configs):
        rets, ms = play(args.env, sets, changes, float(alpha), args.episodes, args.iterations, args.seed)
        se = float(np.std(rets, ddof=1) / np.sqrt(len(rets))) if len(rets) > 1 else 0.0
        print(f"{args.env} {sets} {changes} α={alpha}: {np.mean(rets):.1f} ± {se:.1f} ({len(rets)} episodes, "
              f"{args.iterations} iterations, {ms:.2f} ms a decision)", flush=True)


if __name__ == "__main__":
    main()
