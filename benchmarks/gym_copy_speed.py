"""Iterations/s of the slow, general path (GymCopyModel) against the compiled CartPole search.

The same UCT (c = 50, γ = 0.99, uniform rollouts to depth 500) searches from the same start states
(gymnasium ``CartPole-v1`` resets, seeds 0..starts-1) four ways:

* ``compiled``: ``agent.envs.make_search("cartpole")``, the numba kernel over the functional model;
* ``reference-functional``: the plain-Python ReferenceSearch over the functional CartPoleModel;
* ``gym-copy``: ReferenceSearch over :class:`~agent.models.gym_copy.GymCopyModel` of gymnasium's
  own CartPole-v1, as ``gym_spec`` builds it (a copy per tree step, rollouts on one copy);
* ``gym-copy-every-step``: the same with ReferenceSearch's own rollout leaf (a copy per step).

Run (from the repository root): ``.venv/bin/python benchmarks/gym_copy_speed.py`` (writes
results/gym_copy_speed.json; ``--quick`` for a smoke run that writes nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from agent.envs import make_model, make_search
from agent.envs.gym_copy import gym_spec
from agent.models.cartpole import CartPoleState
from agent.search.reference import ReferenceSearch
from agent.search.types import Budget, SearchConfig

CONFIG = SearchConfig(c=50.0)  # the built-in cartpole's config


def rate(search, states: list, iterations: int) -> float:
    """Iterations/s of one search from each of ``states`` (planning states at step 0)."""
    iters, secs = 0, 0.0
    for i, state in enumerate(states):
        res = search.search(state, 0, Budget(iterations=iterations), seed=i)
        iters += res.iterations
        secs += res.elapsed_ms / 1e3
    return iters / secs


def measure(searches: dict, repeats: int) -> dict:
    """Each ``(search, states, iterations)`` timed ``repeats`` times, round-robin; the best rate is the
    least disturbed by other load on the machine, and is the one reported."""
    rates: dict[str, list[float]] = {name: [] for name in searches}
    for _ in range(repeats):
        for name, (search, states, iterations) in searches.items():
            rates[name].append(rate(search, states, iterations))
    return {name: {"iterations": searches[name][2], "searches": len(searches[name][1]),
                   "iterations_per_s": round(max(r), 1), "us_per_iteration": round(1e6 / max(r), 2),
                   "all_iterations_per_s": [round(x, 1) for x in r]} for name, r in rates.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--starts", type=int, default=5, help="start states (gymnasium reset seeds 0..N-1)")
    ap.add_argument("--slow-iterations", type=int, default=2000, help="iterations per search, Python searches")
    ap.add_argument("--fast-iterations", type=int, default=50000, help="iterations per search, compiled")
    ap.add_argument("--repeats", type=int, default=3, help="timings of each search (the best is reported)")
    ap.add_argument("--out", default="results/gym_copy_speed.json")
    ap.add_argument("--quick", action="store_true", help="a few iterations, nothing written")
    given = list(sys.argv[1:] if argv is None else argv)
    args = ap.parse_args(given)
    if args.quick:
        args.starts, args.slow_iterations, args.fast_iterations, args.repeats = 2, 50, 500, 1

    load = os.getloadavg()
    spec = gym_spec("gym-cartpole-v1", "CartPole-v1", search_config=CONFIG)
    world = spec.make_world()
    gym_states, obs = [], []
    for seed in range(args.starts):
        world.reset(seed)
        gym_states.append(world.model_state())
        obs.append(CartPoleState(*(float(v) for v in world.obs)))

    compiled = make_search("cartpole", config=CONFIG)
    compiled.warm_up()  # numba: compiled (or loaded from the cache) before timing
    gym_model = spec.make_model()
    rows = measure({
        "compiled": (compiled, obs, args.fast_iterations),
        "reference-functional": (ReferenceSearch(make_model("cartpole"), CONFIG), obs, args.slow_iterations),
        "gym-copy": (spec.make_search(), gym_states, args.slow_iterations),
        "gym-copy-every-step": (ReferenceSearch(gym_model, CONFIG), gym_states, args.slow_iterations),
    }, args.repeats)
    for name, row in rows.items():
        print(f"{name:>22}: {row['iterations_per_s']:>10.0f} iterations/s  ({row['us_per_iteration']} µs each)")
    speedup = rows["compiled"]["iterations_per_s"] / rows["gym-copy"]["iterations_per_s"]
    print(f"compiled / gym-copy: {speedup:.0f}x")
    if args.quick:
        return 0
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "command": " ".join([".venv/bin/python", "benchmarks/gym_copy_speed.py", *given]),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "python": platform.python_version(), "gymnasium": gym.__version__, "numpy": np.__version__},
        "config": {"c": CONFIG.c, "gamma": CONFIG.gamma, "max_depth": CONFIG.max_depth, "leaf": CONFIG.leaf,
                   "starts": args.starts, "repeats": args.repeats},
        "load_average": {"before": [round(x, 2) for x in load], "after": [round(x, 2) for x in os.getloadavg()]},
        "rows": rows,
        "compiled_over_gym_copy": round(speedup, 1),
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
