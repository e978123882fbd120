"""The competition template's own evaluator on our entry and on the template's baseline, side by side.

Copies a checkout of the template (``--template``; github.com/scope-lab-vu/ns-gym-comp-template, which CI cannot
fetch) twice: into one ``pamcts nsgym submission`` writes our entry (default options: PA-MCTS at 20 ms a decision,
the template's PPO on Ant-v5); the other keeps the template's ``example_submission.get_agent`` (its README's way:
NS-Gym's MCTS on FrozenLake and CartPole, the PPO on Ant). Each runs the template's ``evaluator.evaluate_local``
(every env at every notification level, ``--episodes`` episodes from seed 42) with its root and ``src``
importable, and the template's ``results/*/summary.json`` files are gathered into one table.

    .venv/bin/python benchmarks/competition.py --template ../ns-gym-comp-template --out results
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from agent.experiments.submission import SubmissionOptions, write_submission

RUN = "import evaluator{swap}; evaluator.evaluate_local(num_episodes={episodes}, start_seed=42)"
#: The exact schedule-aware optimal policy (``policy[t][cell]``, from stdin) played in the template's FrozenLake env
#: at every level, on the evaluator's seeds: the FrozenLake oracle.
ORACLE = """
import json, sys, warnings
warnings.simplefilter("ignore")
import gymnasium as gym
import AAMAS_Comp  # noqa: F401
policy = json.loads(sys.stdin.read())
out = {}
for label, full, delta in (("notify-full", True, True), ("notify-change", True, False), ("notify-none", False, False)):
    env = gym.make("ExampleNSFrozenLake-v0", change_notification=full, delta_change_notification=delta,
                   disable_env_checker=True, order_enforce=False)
    wins = []
    for seed in range(42, 42 + {episodes}):
        obs, _ = env.reset(seed=seed)
        done, t, total = False, 0, 0.0
        while not done:
            obs, r, term, trunc, _ = env.step(policy[min(t, len(policy) - 1)][int(obs["state"])])
            t, total, done = t + 1, total + float(getattr(r, "reward", r)), term or trunc
        wins.append(total)
    out[label] = wins
print(json.dumps(out))
"""
SWAP = ", example_submission; evaluator.get_agent = example_submission.get_agent"


def evaluate(root: Path, episodes: int, baseline: bool) -> dict[str, dict]:
    """Run the template's evaluator in ``root``; its aggregate summary per ``env__level``."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)]), "PYTHONWARNINGS": "ignore"}
    code = RUN.format(swap=SWAP if baseline else "", episodes=episodes)
    subprocess.run([sys.executable, "-c", code], cwd=root, env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    summaries = sorted((root / "results").glob("*/summary.json"))
    return {p.parent.name: json.loads(p.read_text())["aggregate"] for p in summaries}


ORDER = ("FrozenLake", "CartPole", "Ant", "notify-full", "notify-change", "notify-none")


def _rank(key: str) -> tuple[int, ...]:
    return tuple(next((i for i, word in enumerate(ORDER) if word in part), len(ORDER)) for part in key.split("__"))


def lake_policy(k: float = 0.025, steps: int = 100) -> list[list[int]]:
    """The exact schedule-aware optimal policy of the template's FrozenLake (4x4, p 1 − k·(t + 1) at move t):
    ``policy[t][cell]``, by backward induction on the undiscounted return."""
    from agent.envs import get as get_env
    from agent.envs.nsgym import slip_ahead
    from agent.policies.optimal import schedule_q

    lake = get_env("frozenlake")
    start = lake.make_params({"map": "SFFF/FHFH/FFFH/HFFG", "p": "1"})
    tables = [lake.make_model(slip_ahead(start, {"p": -k}, t + 1)).tables for t in range(steps)]
    return [q.argmax(axis=1).tolist() for q in schedule_q(tables)]


def oracle(root: Path, episodes: int) -> dict[str, list[float]]:
    """The FrozenLake oracle's returns per level in the template at ``root`` (its env, the evaluator's seeds)."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(root / "src"), str(root)]), "PYTHONWARNINGS": "ignore"}
    out = subprocess.run([sys.executable, "-c", ORACLE.replace("{episodes}", str(episodes))], cwd=root, env=env,
                         input=json.dumps(lake_policy()), capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(rows: dict[str, dict[str, dict]], episodes: int) -> str:
    """The markdown table of both entries per env and level (s.e. from the evaluator's population std)."""
    out = ["| env | level | ours: reward | ours: decision ms | baseline: reward | baseline: decision ms |",
           "|---|---|---|---|---|---|"]
    for key in sorted(rows["ours"], key=_rank):
        env, level = key.split("__")
        cells = []
        for who in ("ours", "baseline"):
            a = rows[who][key]
            se = a["std_total_reward"] / max(episodes - 1, 1) ** 0.5
            cells += [f"{a['mean_total_reward']:.3f} ± {se:.3f}", f"{a['mean_decision_time'] * 1e3:.2f}"]
        out.append(f"| {env} | {level} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--template", type=Path, help="a checkout of the competition template (required but for --report)")
    ap.add_argument("--commit", default=None, help="the template's commit, for the report (default: git's, if a clone)")
    ap.add_argument("--episodes", type=int, default=10, help="episodes per env and level (the evaluator's default)")
    ap.add_argument("--out", type=Path, default=Path("results"))
    ap.add_argument("--report", action="store_true", help="only rewrite competition.md from --out's competition.json")
    args = ap.parse_args()
    if args.report:
        stored = json.loads((args.out / "competition.json").read_text())
        return write_report(args.out, stored["meta"], stored["rows"])
    if args.template is None:
        ap.error("--template DIR is required")
    rows, seconds = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for who in ("ours", "baseline"):
            root = Path(tmp) / who
            shutil.copytree(args.template, root, ignore=shutil.ignore_patterns(".git", "results", ".venv"))
            if who == "ours":
                write_submission(root, SubmissionOptions())
            start = time.perf_counter()
            rows[who] = evaluate(root, args.episodes, baseline=who == "baseline")
            seconds[who] = round(time.perf_counter() - start, 1)
            if who == "baseline":
                oracle_returns = oracle(root, args.episodes)
    args.out.mkdir(parents=True, exist_ok=True)
    meta = {"command": " ".join(["benchmarks/competition.py", *sys.argv[1:]]), "episodes": args.episodes,
            "seeds": f"42-{41 + args.episodes}", "python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "wall_s": seconds, "template_commit": args.commit or commit_of(args.template)}
    meta["frozenlake_oracle"] = oracle_returns
    (args.out / "competition.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1) + "\n")
    write_report(args.out, meta, rows)


def oracle_text(meta: dict) -> str:
    """The FrozenLake oracle's line of the report (where the run measured it)."""
    returns = meta.get("frozenlake_oracle")
    if not returns:
        return ""
    per = ", ".join(f"{level} {sum(r) / len(r):.3f}" for level, r in returns.items())
    return (f"\nThe FrozenLake oracle (the exact schedule-aware optimal policy, expected return 0.927, played in the "
            f"template's env on the same seeds): {per}.\n")


def commit_of(root: Path) -> str | None:
    """The commit of a git clone at ``root`` (None where it is not one)."""
    out = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return out.stdout.strip() or None if out.returncode == 0 else None


def write_report(out: Path, meta: dict, rows: dict[str, dict[str, dict]]) -> None:
    """``competition.md`` from a run's meta and rows."""
    episodes, seconds = meta["episodes"], meta["wall_s"]
    text = (f"# The competition template's evaluator: our entry against its baseline\n\n"
            f"`.venv/bin/python {meta['command']}` (the template at commit {meta.get('template_commit')}); "
            f"{episodes} episodes per env and level, seeds {meta['seeds']}; reward: mean ± s.e. over the "
            f"episodes (the evaluator prints the standard deviation); decision ms: the evaluator's mean. Ours: "
            f"`pamcts nsgym submission` with no option (PA-MCTS at 20 ms a decision; Ant-v5: the template's PPO, "
            f"model-free). Baseline: the template's `example_submission.py` (NS-Gym's MCTS, d=50 m=100 on "
            f"FrozenLake, d=5 m=20 on CartPole; the same PPO on Ant-v5). Python {meta['python']}, "
            f"{meta['cpus']} CPUs; wall s: {seconds}.\n\n{table(rows, episodes)}\n{oracle_text(meta)}")
    (out / "competition.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
