"""``pamcts bench``: D consecutive decisions along an episode in one process, timed."""

from __future__ import annotations

import resource
import time

import numpy as np

from agent.experiments.evaluate import EvalSpec, build_planner
from agent.seeding import decision_seed


def bench(spec: EvalSpec, decisions: int) -> dict:
    """Plan ``decisions`` decisions (the world starts a new episode when one ends)."""
    from agent.envs import make_params, make_world

    spec.validate()
    t0 = time.perf_counter()
    planner = build_planner(spec)  # compiles / loads the kernel and warms it up
    warm_s = time.perf_counter() - t0
    world = make_world(spec.env, make_params(spec.env, spec.sets))
    episode = 0
    world.reset(spec.seed)
    budget = spec.budget()
    ms, iters, steps = [], 0, 0
    for k in range(decisions):
        d = planner.decide(world.model_state(), world.t, budget, decision_seed(spec.seed, episode, k))
        ms.append(d.decision_ms)
        iters += d.iterations
        steps += d.model_steps
        _, _, term, trunc = world.step(d.action)
        if term or trunc or world.t >= planner.search.model.max_steps:
            episode += 1
            world.reset(spec.seed + episode)
    arr = np.asarray(ms)
    total_s = arr.sum() / 1e3
    tree = getattr(planner.search, "tree_bytes", None)
    return {
        "env": spec.env,
        "params": make_params(spec.env, spec.sets).to_dict(),
        "method": spec.method,
        "alpha": spec.effective_alpha,
        "iterations": spec.iterations,
        "budget_ms": spec.budget_ms,
        "decisions": decisions,
        "episodes_started": episode + 1,
        "iterations_per_s": iters / total_s if total_s > 0 else 0.0,
        "model_steps_per_s": steps / total_s if total_s > 0 else 0.0,
        "mean_iterations": iters / decisions,
        "decision_ms_first": float(arr[0]),
        "decision_ms_p50": float(np.percentile(arr, 50)),
        "decision_ms_p99": float(np.percentile(arr, 99)),
        "decision_ms_max": float(arr.max()),
        "deadline_misses": int((arr > spec.budget_ms).sum()) if spec.budget_ms else 0,
        "tree_mb": tree / 2**20 if tree is not None else None,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "warm_up_s": warm_s,
    }
