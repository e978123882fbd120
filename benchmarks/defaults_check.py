"""The held-out check of the defaults: every tabular setting of Table 1 and the figures, no flags.

For each setting it runs, as a user would::

    pamcts evaluate --env ENV --set p=P --iterations 100 --episodes 300 --seed 23

(the defaults: ``--method pamcts --alpha auto``, the environment's best preset), and the same with
``--paper`` (the paper's faithful algorithm), and compares the mean return with the exact optimum
that ``evaluate`` prints. Writes ``results/defaults_check.json`` and ``results/defaults_check.md``.

Run from the repository root::

    .venv/bin/python benchmarks/defaults_check.py            # both presets, every setting
    .venv/bin/python benchmarks/defaults_check.py --preset best --episodes 100
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

#: The tabular settings of Table 1 and the figures (agent.experiments.grid), and the issue's extra ones.
SETTINGS = [("frozenlake", p) for p in ("1", "5/6", "19/30", "13/30", "1/3", "0.7", "0.9")] + [
    ("cliffwalking", p) for p in ("0", "0.1", "0.2", "0.3", "0.4")]


def run(env: str, p: str, preset: str, episodes: int, iterations: int, seed: int) -> dict:
    """One ``pamcts evaluate`` with no flags but the setting (``--paper`` for the paper's preset)."""
    argv = [sys.executable, "-m", "agent.cli", "evaluate", "--env", env, "--set", f"p={p}", "--iterations",
            str(iterations), "--episodes", str(episodes), "--seed", str(seed), "--json"]
    if preset == "paper":
        argv.append("--paper")
    t0 = time.perf_counter()
    out = subprocess.run(argv, capture_output=True, text=True, check=True)
    d = json.loads(out.stdout.strip().splitlines()[-1])
    return {"env": env, "p": p, "preset": preset, "alpha": d["alpha"], "mean": d["mean_return"],
            "se": d["stderr"], "optimum": d["optimal_value"], "fraction": d["mean_return"] / d["optimal_value"],
            "sweep_s": d.get("alpha_selection_s"), "wall_s": time.perf_counter() - t0,
            "command": " ".join(["pamcts", *argv[3:]])}


def markdown(rows: list[dict], episodes: int, iterations: int, seed: int) -> str:
    """The table of results/defaults_check.md."""
    lines = [f"# Defaults against the exact optimum ({iterations} iterations, {episodes} episodes, seed {seed})", "",
             "Command: `.venv/bin/python benchmarks/defaults_check.py`; each row is `pamcts evaluate --env ENV "
             f"--set p=P --iterations {iterations} --episodes {episodes} --seed {seed}` (best) or the same with "
             "`--paper`. Mean return ± s.e.; % of the exact optimum.", "",
             "| env | p | optimum | best: α | best | % | paper: α | paper | % |",
             "|---|---|---|---|---|---|---|---|---|"]
    by = {(r["env"], r["p"], r["preset"]): r for r in rows}
    for env, p in SETTINGS:
        b, q = by.get((env, p, "best")), by.get((env, p, "paper"))
        ref = b or q
        if ref is None:
            continue
        cells = [f"{x['alpha']:g} | {x['mean']:.3f} ± {x['se']:.3f} | {100 * x['fraction']:.0f} %" if x else "— | — | —"
                 for x in (b, q)]
        lines.append(f"| {env} | {p} | {ref['optimum']:.3f} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", action="append", choices=("best", "paper"))
    ap.add_argument("--episodes", type=int, default=300)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--seed", type=int, default=23)
    ap.add_argument("--out", default="results/defaults_check")
    args = ap.parse_args()
    rows = []
    for preset in args.preset or ["best", "paper"]:
        for env, p in SETTINGS:
            r = run(env, p, preset, args.episodes, args.iterations, args.seed)
            print(f"{preset:<6} {env:<13} p={p:<6} α={r['alpha']:<5g} {r['mean']:.3f} ± {r['se']:.3f} "
                  f"({100 * r['fraction']:.0f} % of {r['optimum']:.3f})"
                  + ("" if r["sweep_s"] is None else f" sweep {r['sweep_s']:.1f} s"), flush=True)
            rows.append(r)
    Path(args.out + ".json").write_text(json.dumps(rows, indent=1) + "\n")
    Path(args.out + ".md").write_text(markdown(rows, args.episodes, args.iterations, args.seed))


if __name__ == "__main__":
    main()
