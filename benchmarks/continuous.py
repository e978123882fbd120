"""Continuous-action PA-MCTS against the stale policy, on changes the policy was not trained for.

Each row is ``pamcts evaluate`` (:func:`agent.experiments.evaluate.evaluate`) on a registered environment with a
box action, in gymnasium's own env with its attributes set: the stale SAC policy alone (``policy``: ``--method
dqn``), the default (no option: α swept on the setting, :data:`agent.envs.continuous.BOX_PRESET`), the search
alone (``alpha=0``: ``--method mcts``), PA-MCTS at α = 0.5, and the default at 10 times the candidates
(``default x10``), and an oracle where one is trained (``oracle``: a SAC trained as the stale one was, on the cell's
params, alone; ``--train-oracles`` trains the missing ones into ``benchmarks/oracles/``). A cell changes the params
once, at the start (the model the search plans on has them), or moves them every step (``drift``: ``--drift
KEY=RATE``, the agent told each step's params). Episode ``i`` of every row starts from the same state (``--seed``),
so each row's gain over the stale policy is paired: mean ± its s.e.

    .venv/bin/python benchmarks/continuous.py --seed 9001 --episodes 30 --out results
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Per environment, its cells: a name, then ``--set`` strings or ``("drift", rules)``.
CELLS: dict[str, dict[str, Any]] = {
    "pendulum": {"unchanged": {}, "mass x2": {"m": "2"}, "length x1.5": {"l": "1.5"},
                 "held out: gravity x1.3": {"g": "13"}, "drift: mass +0.005 a step": ("drift", ("m=0.005",))},
    "mountaincar_continuous": {"unchanged": {}, "power x0.6": {"power": "0.0009"},
                               "drift: power -0.0000006 a step": ("drift", ("power=-0.0000006",))},
    "ant": {"unchanged": {}, "torso mass x0.5": {"torso_mass": "0.163625"}, "torso mass x2": {"torso_mass": "0.6545"},
            "gravity x1.5": {"gravity": "14.715"}, "drift: torso mass +0.001 a step": ("drift", ("torso_mass=0.001",))},
}
#: Per environment, its episodes' step limit in these rows (None: its own).
MAX_STEPS = {"ant": 300}
#: The rows: a name, then ``(method, alpha, candidates multiplier)``.
METHODS = {"policy": ("dqn", None, 1), "default": ("pamcts", None, 1), "alpha=0": ("mcts", None, 1),
           "alpha=0.5": ("pamcts", 0.5, 1), "default x10": ("pamcts", None, 10), "oracle": ("dqn", None, 1)}
#: The cells with an oracle: the gymnasium env's attributes its SAC is trained with.
ORACLES = {("pendulum", "mass x2"): {"m": 2.0}, ("pendulum", "length x1.5"): {"l": 1.5},
           ("pendulum", "held out: gravity x1.3"): {"g": 13.0},
           ("mountaincar_continuous", "power x0.6"): {"power": 0.0009}}
ORACLE_DIR = Path(__file__).resolve().parent / "oracles"


def oracle_path(env: str, cell: str) -> Path:
    """Where the oracle of ``cell`` is kept (a ``.npz`` and its ``.json``)."""
    slug = "".join(c if c.isalnum() else "-" for c in cell.split(": ")[-1]).strip("-")
    return ORACLE_DIR / f"{env}-{slug}.npz"


def train_oracle(key: tuple[str, str]) -> str:
    """Train the oracle of ``key`` as the env's shipped stale SAC was trained (its sidecar's steps, seed and SAC
    keywords), on the cell's params."""
    from agent.envs import get
    from agent.policies.checkpoints import CHECKPOINT_DIR
    from agent.policies.sb3 import train_sac

    meta = json.loads((CHECKPOINT_DIR / f"{get(key[0]).box.policy}.json").read_text())
    out = oracle_path(*key).with_suffix("")
    out = out.relative_to(Path.cwd()) if out.is_relative_to(Path.cwd()) else out  # the sidecar's command, portable
    train_sac(meta["env"], meta["steps"], meta["seed"], out, sac_kwargs=meta.get("sac"), attrs=ORACLES[key])
    return str(out)


def row(task: tuple[str, str, str, int, int, int]) -> dict[str, Any]:
    """One row: ``episodes`` episodes of one method on one cell, through ``evaluate``."""
    from agent.envs import names
    from agent.experiments.evaluate import EvalSpec, evaluate

    env, cell, method, iterations, episodes, seed = task
    if env not in names() or (method == "oracle" and not oracle_path(env, cell).exists()):
        return {}
    kind, alpha, times = METHODS[method]
    change = CELLS[env][cell]
    sets, drift = ({}, change[1]) if isinstance(change, tuple) else (change, ())
    res = evaluate(EvalSpec(env=env, sets=sets, drift=drift, method=kind, alpha=alpha, episodes=episodes, seed=seed,
                            iterations=None if kind == "dqn" else iterations * times, max_steps=MAX_STEPS.get(env),
                            checkpoint=str(oracle_path(env, cell)) if method == "oracle" else None),
                   workers=1, progress=False)
    return {"env": env, "cell": cell, "method": method, "alpha": res["alpha"], "candidates": res["iterations"] or 0,
            "episodes": episodes, "seed": seed, "returns": res["returns"], "mean": res["mean_return"],
            "se": res["stderr"], "ms": res["mean_decision_ms"], "p99_ms": res["p99_decision_ms"],
            "steps_per_s": res["model_steps_per_s"],
            "sweep_s": res.get("alpha_selection_s"), "max_steps": MAX_STEPS.get(env)}


def paired(rows: list[dict]) -> None:
    """Each row's gain over the stale policy on the same start states: ``vs_policy`` mean and paired s.e."""
    base = {(r["env"], r["cell"]): np.array(r["returns"]) for r in rows if r["method"] == "policy"}
    for r in rows:
        d = np.array(r["returns"]) - base[(r["env"], r["cell"])]
        r["vs_policy"], r["vs_policy_se"] = float(d.mean()), float(d.std(ddof=1) / np.sqrt(len(d)))


def report(rows: list[dict], runs: dict[str, dict]) -> str:
    """The markdown table (``runs``: the run of each environment's rows)."""
    made = [f"- {env}: `{m['command']}` ({m['episodes']} episodes a row, seed {m['seed']}, {m['iterations']} "
            f"candidates a decision{'' if MAX_STEPS.get(env) is None else f', {MAX_STEPS[env]}-step episodes'}; "
            f"Python {m['python']}, {m['cpus']} CPUs, two rows at a time, {m['wall_s']:.0f} s)"
            for env, m in runs.items()]
    lines = ["# Continuous actions: PA-MCTS against the stale SAC\n", *made,
             "\nEpisode i starts from the same state in every row of a cell. Return mean ± s.e.; vs policy: the mean "
             "gain over the stale policy on the same start states ± its paired s.e.; α: the α mixed (the default's: "
             "the preset's); ms: a decision, mean and 99th percentile; steps/s: the search's model steps a second of "
             "decision time.\n",
             "| env | cell | method | α | candidates | return | vs policy | decision ms (p99) | steps/s |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['env']} | {r['cell']} | {r['method']} | {r['alpha']:g} | {r['candidates']} | "
                     f"{r['mean']:.1f} ± {r['se']:.1f} | {r['vs_policy']:+.1f} ± {r['vs_policy_se']:.1f} | "
                     f"{r['ms']:.2f} ({r['p99_ms']:.1f}) | {r['steps_per_s']:,.0f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--seed", type=int, default=9001)
    ap.add_argument("--iterations", type=int, default=100, help="candidates a decision")
    ap.add_argument("--envs", default=",".join(CELLS), help="comma-separated environments")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated rows")
    ap.add_argument("--merge", action="store_true", help="keep the stored rows of the other environments")
    ap.add_argument("--train-oracles", action="store_true", help="train the missing oracles first")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--name", default="continuous", help="the results' file name, without suffix (default continuous)")
    args = ap.parse_args()
    envs = args.envs.split(",")
    if args.episodes < 2 or args.iterations < 1 or any(e not in CELLS for e in envs):
        ap.error(f"--episodes: at least 2; --iterations: at least 1; --envs: of {', '.join(CELLS)}")
    methods = ["policy", *(m for m in args.methods.split(",") if m != "policy")]  # the paired baseline always
    if any(m not in METHODS for m in methods):
        ap.error(f"--methods: of {', '.join(METHODS)}")
    todo = [(env, cell, m, args.iterations, args.episodes, args.seed) for env in envs for cell in CELLS[env]
            for m in methods]
    start = time.time()
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        if args.train_oracles:
            missing = [k for k in ORACLES if k[0] in envs and not oracle_path(*k).exists()]
            print("trained:", pool.map(train_oracle, missing, chunksize=1), flush=True)
        rows = [r for r in pool.map(row, todo, chunksize=1) if r]
    paired(rows)
    meta = {"command": " ".join([".venv/bin/python benchmarks/continuous.py", *sys.argv[1:]]),
            "episodes": args.episodes, "seed": args.seed, "iterations": args.iterations,
            "python": platform.python_version(), "cpus": os.cpu_count(), "wall_s": round(time.time() - start, 1)}
    args.out.mkdir(parents=True, exist_ok=True)
    stored = args.out / f"{args.name}.json"
    runs = {e: meta for e in envs}
    if args.merge and stored.exists():
        old = json.loads(stored.read_text())
        rows = [r for r in old["rows"] if r["env"] not in envs] + rows
        runs = {**old.get("runs", {}), **runs}
    stored.write_text(json.dumps({"runs": runs, "rows": rows}, indent=1) + "\n")
    (args.out / f"{args.name}.md").write_text(report(rows, runs))
    print(report(rows, runs))


if __name__ == "__main__":
    main()
