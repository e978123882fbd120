"""Drift tracking: how far the drift estimators' estimates lie from NS-Gym's true drifting parameters.

The competition's two example schedules, played in NS-Gym's own envs (``ns-gym`` 1.0.12):

* FrozenLake-v1 4x4, intended-move probability -0.025 every step from [1, 0, 0]
  (``DistributionDecrementUpdate(ContinuousScheduler(), k=0.025)``), uniformly random actions;
* CartPole-v1, masspole +0.1 every step (``IncrementUpdate(ContinuousScheduler(), k=0.1)``), gravity
  a random walk of s.d. 1 every 3 steps (``RandomWalk(PeriodicScheduler(period=3))``), observed as
  NS-Gym returns it (float32), with random actions and with a lean-following policy (push towards
  the side the pole falls to: longer episodes).

The estimator starts each episode from the initial params (NS-Gym's reset restores them) and sees
only (state, action, next state). After each step its estimate is compared with the params the env
used for that step (``params()``), and its one-step extrapolation with those of the next step
(``params(ahead=1)``); "stale" is the initial params kept. Reported: mean absolute error over the
steps of an episode, mean ± s.e. over episodes.

Run from the repository root (with ``ns-gym`` installed)::

    .venv/bin/python benchmarks/drift_tracking.py --episodes 50 --out results/drift_tracking.md
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from agent.envs import make_drift_estimator
from agent.models.cartpole import CartPoleParams
from agent.models.frozenlake import FrozenLakeParams
from agent.models.tabular import TabularState

LAKE4 = ("SFFF", "FHFH", "FFFH", "HFFG")


def mean_se(values: list[float]) -> str:
    """``mean ± s.e.`` of per-episode values."""
    m = statistics.fmean(values)
    se = statistics.stdev(values) / len(values) ** 0.5 if len(values) > 1 else 0.0
    return f"{m:.4g} ± {se:.2g}"


def lake_env() -> Any:
    import gymnasium as gym
    from ns_gym.schedulers import ContinuousScheduler
    from ns_gym.update_functions import DistributionDecrementUpdate
    from ns_gym.wrappers import NSFrozenLakeWrapper

    fn = DistributionDecrementUpdate(ContinuousScheduler(), k=0.025)
    return NSFrozenLakeWrapper(gym.make("FrozenLake-v1", is_slippery=False), {"P": fn}, change_notification=False,
                               delta_change_notification=False, initial_prob_dist=[1, 0, 0])


def cartpole_env() -> Any:
    import gymnasium as gym
    from ns_gym.schedulers import ContinuousScheduler, PeriodicScheduler
    from ns_gym.update_functions import IncrementUpdate, RandomWalk
    from ns_gym.wrappers import NSClassicControlWrapper

    fns = {"masspole": IncrementUpdate(ContinuousScheduler(), k=0.1),
           "gravity": RandomWalk(PeriodicScheduler(period=3))}
    return NSClassicControlWrapper(gym.make("CartPole-v1"), fns, change_notification=False)


def lake_episode(env: Any, seed: int, options: dict[str, Any], est: Any = None) -> dict[str, list[float]]:
    """Errors per step of p (estimate, one step ahead, stale) in one episode; ``est`` given: that
    estimator, kept across episodes and told the episode step (pooled), else a fresh one."""
    obs, _ = env.reset(seed=seed)
    pooled = est is not None
    if not pooled:
        est = make_drift_estimator("frozenlake", FrozenLakeParams(desc=LAKE4), **options)
    rng = np.random.default_rng(seed)
    out: dict[str, list[float]] = {"est": [], "ahead": [], "stale": []}
    cell, t, done, ahead = int(obs["state"]), 0, False, None
    while not done:
        action = int(rng.integers(4))
        obs, _, term, trunc, _ = env.step(action)
        p_true = float(env.transition_prob[0])
        if ahead is not None:
            out["ahead"].append(abs(ahead - p_true))
        nxt = int(obs["state"])
        est.observe(TabularState(cell, t), action, TabularState(nxt, t + 1), t=t if pooled else None)
        out["est"].append(abs(est.params().p - p_true))
        out["stale"].append(abs(1.0 - p_true))
        ahead = est.params(ahead=1).p
        cell, t, done = nxt, t + 1, term or trunc
    return out


def lean(obs: np.ndarray, rng: np.random.Generator) -> int:
    """Push towards the side the pole falls to."""
    return int(obs[2] + 0.5 * obs[3] > 0)


def cartpole_episode(env: Any, seed: int, options: dict[str, Any], policy: Callable) -> dict[str, list[float]]:
    """Absolute errors per step of gravity and masspole (estimate, one step ahead, stale) in one episode."""
    obs, _ = env.reset(seed=seed)
    est = make_drift_estimator("cartpole", CartPoleParams(), **options)
    rng = np.random.default_rng(seed)
    keys = ("gravity", "masspole")
    out: dict[str, list[float]] = {f"{k}_{w}": [] for k in keys for w in ("est", "ahead", "stale")}
    state, done, ahead = np.asarray(obs["state"], dtype=np.float64), False, None
    start = CartPoleParams()
    while not done:
        action = policy(state, rng)
        obs, _, term, trunc, _ = env.step(action)
        nxt = np.asarray(obs["state"], dtype=np.float64)
        true = {k: float(getattr(env.unwrapped, k)) for k in keys}
        est.observe(state, action, nxt)
        got = est.params()
        for k in keys:
            out[f"{k}_est"].append(abs(getattr(got, k) - true[k]))
            out[f"{k}_stale"].append(abs(getattr(start, k) - true[k]))
            if ahead is not None:
                out[f"{k}_ahead"].append(abs(getattr(ahead, k) - true[k]))
        ahead = est.params(ahead=1)
        state, done = nxt, term or trunc
    return out


def summarise(episodes: list[dict[str, list[float]]]) -> dict[str, str]:
    """Per metric: mean over episodes of the per-episode mean absolute error."""
    return {k: mean_se([statistics.fmean(e[k]) for e in episodes if e[k]]) for k in episodes[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--out", default="")
    args = parser.parse_args()
    warnings.filterwarnings("ignore")
    seeds = range(args.episodes)
    lines = ["# Drift tracking on the competition's example schedules", "",
             f"Command: `.venv/bin/python benchmarks/drift_tracking.py --episodes {args.episodes}"
             + (f" --out {args.out}`" if args.out else "`"),
             "", f"{args.episodes} episodes (seeds 0–{args.episodes - 1}); mean absolute error over an episode's "
             "steps, "
             "mean ± s.e. over episodes. `est`: the estimate of the params used at that step; `ahead`: the "
             "previous step's one-step extrapolation; `stale`: the initial params kept. Timed on a loaded "
             "2-core machine.", ""]
    lake_rows = [("default (half-life 40, trend, prior 5)", {}, False), ("half-life 10", {"half_life": 10.0}, False),
                 ("no trend", {"trend": False}, False), ("prior 50", {"prior": 50.0}, False),
                 ("pooled over episodes (t = episode step)", {}, True),
                 ("pooled, half-life 10", {"half_life": 10.0}, True)]
    lines += ["## FrozenLake 4x4, p −0.025 every step from [1, 0, 0], random actions", "",
              "| estimator | p est | p ahead | p stale | steps/episode | ms/step |", "|---|---|---|---|---|---|"]
    env = lake_env()
    lake_episode(env, 0, {})  # warm-up: the registry's first load is not timed
    for name, opts, pooled in lake_rows:
        t0 = time.perf_counter()
        est = make_drift_estimator("frozenlake", FrozenLakeParams(desc=LAKE4), **opts) if pooled else None
        eps = [lake_episode(env, s, opts, est) for s in seeds]
        ms = (time.perf_counter() - t0) * 1e3 / sum(len(e["est"]) for e in eps)
        r = summarise(eps)
        n = statistics.fmean(len(e["est"]) for e in eps)
        lines.append(f"| {name} | {r['est']} | {r['ahead']} | {r['stale']} | {n:.1f} | {ms:.2f} |")
        print(lines[-1], flush=True)
    cart_rows = [("default (gravity level h 0.25, masspole line h 4)", {}),
                 ("both lines, h 4", {"trend": True, "half_life": 4.0}),
                 ("both lines, h 1", {"trend": True, "half_life": 1.0})]
    env = cartpole_env()
    for pname, policy in (("random actions", lambda s, rng: int(rng.integers(2))), ("lean-following policy", lean)):
        lines += ["", f"## CartPole, masspole +0.1 every step, gravity random walk (s.d. 1) every 3 steps, {pname}", "",
                  "| estimator | gravity est | gravity ahead | gravity stale | masspole est | masspole ahead "
                  "| masspole stale | steps/episode | ms/step |", "|---|---|---|---|---|---|---|---|---|"]
        for name, opts in cart_rows:
            t0 = time.perf_counter()
            eps = [cartpole_episode(env, s, opts, policy) for s in seeds]
            ms = (time.perf_counter() - t0) * 1e3 / sum(len(e["gravity_est"]) for e in eps)
            r = summarise(eps)
            n = statistics.fmean(len(e["gravity_est"]) for e in eps)
            lines.append(f"| {name} | {r['gravity_est']} | {r['gravity_ahead']} | {r['gravity_stale']} | "
                         f"{r['masspole_est']} | {r['masspole_ahead']} | {r['masspole_stale']} | {n:.1f} | {ms:.2f} |")
            print(lines[-1], flush=True)
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
