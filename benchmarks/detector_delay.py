"""Detection delay, estimate error and false alarms of the change detector's ``estimate`` mode.

Drives the real worlds (:func:`agent.worlds.classic.make_world`) with uniformly random actions, changes
the true parameters mid-run (mid-episode for CartPole) with ``world.set_params`` after ``--before``
transitions, and feeds every transition to :func:`agent.envs.make_estimator`, which
starts from the stationary params and never sees the true ones.

Run: ``.venv/bin/python benchmarks/detector_delay.py [--seeds 20] [--quick]``. Prints a markdown
table, then one JSON line with every number.

Columns: *test fired*: transitions from the change (the first changed transition counts 1) until the
change test was first over its threshold; *delay*: the same until the first announcement (which waits
for the fit to be precise enough); *first err*: |estimate - truth| of that announcement (relative, in
%, for CartPole); *within 2σ*: share of first estimates whose error is within twice their reported
standard error; *re-ann.*: further announcements per run within the horizon (refinements); *final
err*: error of the belief at the end of the horizon; *FA*: announcements before the change. The
no-change rows report false alarms per 1000 transitions with the belief equal to the truth.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np

from agent.envs import (
    make_estimator,
    make_params,
    make_world,
)

#: (name, env, sets before, sets after, key compared, relative error?)
CHANGES = [
    ("cartpole g 9.8→20", "cartpole", {}, {"gravity": "20"}, "gravity", True),
    ("cartpole g 9.8→50", "cartpole", {}, {"gravity": "50"}, "gravity", True),
    ("cartpole masspole 0.1→1.0", "cartpole", {}, {"masspole": "1.0"}, "masspole", True),
    ("frozenlake p 1→19/30", "frozenlake", {}, {"p": "19/30"}, "p", False),
    ("frozenlake p 1→0.8", "frozenlake", {}, {"p": "0.8"}, "p", False),
    ("frozenlake slip 1→(0.8,0.2,0)", "frozenlake", {}, {"slip": "0.8,0.2,0"}, "p", False),
    ("frozenlake p 19/30→1", "frozenlake", {"p": "19/30"}, {}, "p", False),
    ("cliff p 0→0.2", "cliffwalking", {}, {"p": "0.2"}, "p", False),
    ("cliff p 0.2→0.4", "cliffwalking", {"p": "0.2"}, {"p": "0.4"}, "p", False),
]

#: (name, env, sets): the world and the belief both have these params throughout.
STATIONARY = [
    ("cartpole (deterministic)", "cartpole", {}),
    ("frozenlake p=1", "frozenlake", {}),
    ("frozenlake p=19/30", "frozenlake", {"p": "19/30"}),
    ("cliff p=0", "cliffwalking", {}),
    ("cliff p=0.2", "cliffwalking", {"p": "0.2"}),
]


def value(params: Any, key: str) -> float:
    return float(params.p if key == "p" and hasattr(params, "slip") else getattr(params, key))


def drive(
    env: str, start: Any, after: Any | None, before: int, post: int, seed: int, options: dict | None = None
) -> tuple[list, Any, int]:
    """Run ``before + post`` transitions; the params become ``after`` at transition ``before``.

    Returns the announcements, the estimator, and the first transition index at or after ``before``
    at which the change test was over its threshold (-1: never).
    """
    world = make_world(env, start)
    est = make_estimator(env, start, **(options or {}))
    fired = -1
    rng = np.random.default_rng(seed)
    n_actions = 2 if env == "cartpole" else 4
    episode = 0
    world.reset(seed=seed * 10007)
    out = []
    for t in range(before + post):
        if after is not None and t == before:
            world.set_params(after)
        s = world.model_state()
        a = int(rng.integers(n_actions))
        _, _, term, trunc = world.step(a)
        e = est.observe(s, a, world.model_state())
        if e is not None:
            out.append(e)
        if fired < 0 and t >= before and (e is not None or est.suspected):
            fired = t
        if term or trunc:
            episode += 1
            world.reset(seed=seed * 10007 + episode)
            est.reset_episode()
    return out, est, fired


def _q(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(round(q * (len(xs) - 1))))] if xs else float("nan")


def run_change(
    name: str,
    env: str,
    before_sets: dict,
    after_sets: dict,
    key: str,
    rel: bool,
    seeds: int,
    before: int,
    post: int,
    options: dict | None = None,
) -> dict:
    start, after = make_params(env, before_sets), make_params(env, after_sets)
    truth = value(after, key)
    scale = 100.0 / truth if rel else 1.0
    delays, fired_at, first_err, within, re_ann, final_err, fa, missed = [], [], [], [], [], [], 0, 0
    for seed in range(seeds):
        ests, est, fired = drive(env, start, after, before, post, seed, options)
        if fired >= 0:
            fired_at.append(fired - before + 1)
        fa += sum(e.t < before for e in ests)
        post_ests = [e for e in ests if e.t >= before]
        if not post_ests:
            missed += 1
            continue
        e = post_ests[0]
        delays.append(e.t - before + 1)
        err = abs(value(e.params, key) - truth)
        first_err.append(err * scale)
        within.append(err <= 2 * e.sigma[key] + 1e-12 * max(1.0, truth))
        re_ann.append(len(post_ests) - 1)
        final_err.append(abs(value(est.current, key) - truth) * scale)
    return {
        "name": name,
        "seeds": seeds,
        "detected": seeds - missed,
        "delay_median": _q(delays, 0.5),
        "delay_p90": _q(delays, 0.9),
        "delay_max": max(delays, default=float("nan")),
        "test_fired_median": _q(fired_at, 0.5),
        "test_fired_max": max(fired_at, default=float("nan")),
        "first_err_mean": statistics.fmean(first_err) if first_err else float("nan"),
        "first_err_max": max(first_err, default=float("nan")),
        "within_2sigma": sum(within) / max(1, len(within)),
        "re_announce_mean": statistics.fmean(re_ann) if re_ann else float("nan"),
        "final_err_mean": statistics.fmean(final_err) if final_err else float("nan"),
        "false_alarms_before": fa,
        "relative_pct": rel,
        "before": before,
        "post": post,
    }


def run_stationary(name: str, env: str, sets: dict, seeds: int, n: int, options: dict | None = None) -> dict:
    params = make_params(env, sets)
    alarms = 0
    for seed in range(seeds):
        ests, _, _ = drive(env, params, None, n, 0, 1000 + seed, options)
        alarms += len(ests)
    return {
        "name": name,
        "seeds": seeds,
        "transitions": seeds * n,
        "false_alarms": alarms,
        "false_alarms_per_1000": 1000.0 * alarms / (seeds * n),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--before", type=int, default=300, help="transitions before the change")
    ap.add_argument("--post", type=int, default=1500, help="transitions after the change (tabular)")
    ap.add_argument("--stationary", type=int, default=3000, help="transitions per seed without change")
    ap.add_argument("--max-se", type=float, default=None, help="tabular estimators' max_se (default: theirs)")
    ap.add_argument("--threshold", type=float, default=None, help="tabular estimators' GLR threshold")
    ap.add_argument("--quick", action="store_true", help="5 seeds, shorter runs")
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.post, args.stationary = 5, 800, 1000
    tab = {k: v for k, v in (("max_se", args.max_se), ("threshold", args.threshold)) if v is not None}

    def opts(env: str) -> dict:
        return {} if env == "cartpole" else tab

    t0 = time.perf_counter()
    changes = [
        run_change(
            name, env, b, a, key, rel, args.seeds, args.before, 100 if env == "cartpole" else args.post, opts(env)
        )
        for name, env, b, a, key, rel in CHANGES
    ]
    still = [run_stationary(name, env, sets, args.seeds, args.stationary, opts(env)) for name, env, sets in STATIONARY]
    wall = time.perf_counter() - t0

    print(
        f"{args.seeds} seeds, random actions, change after {args.before} transitions, "
        f"tabular options {tab or 'default'}\n"
    )
    print(
        "| change | detected | test fired median / max | delay median / p90 / max | first err mean / max | "
        "within 2σ | re-ann. | final err | FA |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in changes:
        unit = " %" if r["relative_pct"] else ""
        fmt = "{:.1e}" if r["relative_pct"] else "{:.3f}"
        print(
            f"| {r['name']} | {r['detected']}/{r['seeds']} | {r['test_fired_median']} / {r['test_fired_max']} | "
            f"{r['delay_median']} / {r['delay_p90']} / "
            f"{r['delay_max']} | {fmt.format(r['first_err_mean'])} / {fmt.format(r['first_err_max'])}{unit} | "
            f"{r['within_2sigma']:.0%} | {r['re_announce_mean']:.2f} | {fmt.format(r['final_err_mean'])}{unit} | "
            f"{r['false_alarms_before']} |"
        )
    print("\n| no change | transitions | false alarms | per 1000 |")
    print("|---|---|---|---|")
    for r in still:
        print(f"| {r['name']} | {r['transitions']} | {r['false_alarms']} | {r['false_alarms_per_1000']:.3f} |")
    print()
    print(
        json.dumps(
            {
                "benchmark": "detector_delay",
                "seeds": args.seeds,
                "wall_s": round(wall, 1),
                "tabular_options": tab,
                "changes": changes,
                "stationary": still,
            }
        )
    )


if __name__ == "__main__":
    main()
