"""Env steps/s of the MuJoCo task (Ant-v5) against a bare ``mj_step`` loop and gymnasium's own ``env.step``.

Side by side on the same machine, every case runs the same physics: 16 start states (``MujocoTask.initial``,
gymnasium's reset noise) and ``--steps`` uniform random actions in the ctrl range from each, on through
terminations, one row after the other or (batch) in lockstep:

* ``bare mj_step``: ``data.ctrl[:] = action`` then ``frame_skip`` calls of ``mujoco.mj_step(model, data)``
  on gymnasium's model; its env-step rate is the mj_step rate / frame_skip. The 100 % line.
* ``MujocoTask.step``: one state at a time (restore, step, rnePostConstraint, save, reward).
* ``MujocoTask.step_batch n=16``: 16 rollouts in lockstep through the one scratch MjData.
* ``step_batch + observe_batch n=16``: the same with the observations a search's leaf would read.
* ``gymnasium env.step``: ``gymnasium.make("Ant-v5")`` with its wrappers, for reference.

Every case runs ``--repeats`` times round-robin; the best rate (the least disturbed by other load) is reported.

Run (from the repository root): ``.venv/bin/python benchmarks/mujoco_speed.py --out results`` (writes
results/mujoco_speed.md and results/mujoco_speed.json).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np

from agent.models.mujoco_task import PHYSICS_SPEC, MujocoTask

BATCH = 16


def bare_loop(env: gym.Env, task: MujocoTask, starts: np.ndarray, actions: np.ndarray) -> Callable[[], int]:
    """Each row's episode with the bare mj_step loop on gymnasium's model and data; returns the env steps."""
    raw = env.unwrapped
    model, data, skip, k = raw.model, raw.data, raw.frame_skip, task.physics_size

    def run() -> int:
        for j in range(len(starts)):
            mujoco.mj_setState(model, data, starts[j, :k], PHYSICS_SPEC)
            for action in actions[:, j]:
                data.ctrl[:] = action
                for _ in range(skip):
                    mujoco.mj_step(model, data)
        return actions.shape[0] * len(starts)
    return run


def task_steps(task: MujocoTask, starts: np.ndarray, actions: np.ndarray) -> Callable[[], int]:
    """Each row's episode with ``MujocoTask.step``, one state at a time."""
    def run() -> int:
        for j, state in enumerate(starts):
            for action in actions[:, j]:
                state, _, _ = task.step(state, action)
        return actions.shape[0] * len(starts)
    return run


def task_batch(task: MujocoTask, starts: np.ndarray, actions: np.ndarray, observe: bool) -> Callable[[], int]:
    """All rows in lockstep with ``step_batch`` (and ``observe_batch``) into two pre-allocated buffers."""
    obs = np.empty((len(starts), task.obs_dim))

    def run() -> int:
        a, b = starts.copy(), np.empty_like(starts)
        for step_actions in actions:
            task.step_batch(a, step_actions, out=b)
            if observe:
                task.observe_batch(b, out=obs)
            a, b = b, a
        return actions.shape[0] * len(starts)
    return run


def gym_steps(env: gym.Env, task: MujocoTask, starts: np.ndarray, actions: np.ndarray) -> Callable[[], int]:
    """Each row's episode with gymnasium's wrapped ``env.step`` (float32 actions, as its action space has)."""
    raw, k = env.unwrapped, task.physics_size
    actions = actions.astype(np.float32)

    def run() -> int:
        for j in range(len(starts)):
            env.reset(seed=j)
            mujoco.mj_setState(raw.model, raw.data, starts[j, :k], PHYSICS_SPEC)
            for action in actions[:, j]:
                env.step(action)
        return actions.shape[0] * len(starts)
    return run


def measure(cases: dict[str, Callable[[], int]], repeats: int) -> dict[str, list[float]]:
    """Env steps/s of each case, ``repeats`` times round-robin."""
    rates: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, run in cases.items():
            t0 = time.perf_counter()
            steps = run()
            rates[name].append(steps / (time.perf_counter() - t0))
    return rates


def report(rates: dict[str, list[float]], frame_skip: int) -> dict:
    base = max(rates["bare mj_step"])
    return {name: {"env_steps_per_s": round(max(r), 1), "us_per_env_step": round(1e6 / max(r), 2),
                   "percent_of_bare": round(100 * max(r) / base, 1),
                   "mj_steps_per_s": round(frame_skip * max(r), 1),
                   "all_env_steps_per_s": [round(x, 1) for x in r]} for name, r in rates.items()}


def markdown(result: dict) -> str:
    mach = result["machine"]
    lines = ["# MuJoCo task speed (Ant-v5)", "",
             f"Python {mach['python']}, {mach['cores']} CPUs, mujoco {mach['mujoco']}, gymnasium {mach['gymnasium']}, "
             f"numpy {mach['numpy']}. frame_skip {result['frame_skip']}; a run is {result['batch']} start states × "
             f"{result['steps']} env steps, best of {result['repeats']}. Command: `{result['command']}`.", "",
             "| case | env steps/s | µs per env step | % of bare mj_step |", "|---|---:|---:|---:|"]
    for name, row in result["cases"].items():
        lines.append(f"| {name} | {row['env_steps_per_s']:,.0f} | {row['us_per_env_step']:.1f} | "
                     f"{row['percent_of_bare']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="folder for mujoco_speed.md / .json (none: print only)")
    ap.add_argument("--steps", type=int, default=100, help="env steps from each of the 16 start states")
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    env, task = gym.make("Ant-v5"), MujocoTask()
    rng = np.random.default_rng(1)
    starts = np.stack([task.initial(rng) for _ in range(BATCH)])
    actions = rng.uniform(task.low, task.high, (args.steps, BATCH, task.act_dim))
    cases = {"bare mj_step": bare_loop(env, task, starts, actions),
             "MujocoTask.step": task_steps(task, starts, actions),
             f"MujocoTask.step_batch n={BATCH}": task_batch(task, starts, actions, observe=False),
             f"step_batch + observe_batch n={BATCH}": task_batch(task, starts, actions, observe=True),
             "gymnasium env.step": gym_steps(env, task, starts, actions)}
    rates = measure(cases, args.repeats)
    result = {"benchmark": "mujoco_speed", "env_id": "Ant-v5", "frame_skip": task.options.frame_skip,
              "steps": args.steps, "repeats": args.repeats, "batch": BATCH,
              "command": "python benchmarks/mujoco_speed.py --out results",
              "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "python": platform.python_version(), "mujoco": mujoco.__version__,
                          "gymnasium": gym.__version__, "numpy": np.__version__},
              "cases": report(rates, task.options.frame_skip)}
    text = markdown(result)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "mujoco_speed.md").write_text(text)
        (args.out / "mujoco_speed.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
