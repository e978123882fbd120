"""The generated quality suite: every method against the exact optimum on problems drawn from a seed.

    .venv/bin/python benchmarks/quality.py --seed S [--episodes 100] [--iterations 100] [--budgets 10x,20ms]
        [--large] [--random-maps 4] [--workers W] [--backend local|ray] [--address A] [--out results]

Each seed is a fresh held-out set (agent.experiments.quality). Prints min / 10th percentile / median of each
method's ratio to the optimum, and writes ``quality.json`` (every cell), ``quality.md`` (the tables) and
``figures/quality.png`` (the default's ratio by map and p) under ``--out``. ``--backend ray`` runs the cells as
Ray tasks (a local cluster, or ``--address``'s) with identical numbers.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from agent.experiments.backends import make_backend
from agent.experiments.quality import METHODS, QualityTask, budget_holds, ratio, run_task, suite, summary


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True, help="the suite's seed: its maps and every episode seed")
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--methods", default=",".join(METHODS), help=f"comma list of {', '.join(METHODS)}")
    ap.add_argument("--budgets", default="", help="also the default at 10x the iterations (10x) and under a 20 ms "
                                                 "budget without a cap (20ms), comma list")
    ap.add_argument("--random-maps", type=int, default=4, help="random FrozenLake maps (sizes 4-12)")
    ap.add_argument("--large", action="store_true", help="also a 16x16 and a 32x32 random map (400 steps)")
    ap.add_argument("--only", help="only cells whose name starts with this text (alternatives separated by |)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument("--address", help="Ray cluster address (default: start a local one)")
    ap.add_argument("--out", default="results")
    ap.add_argument("--name", default="quality", help="the output files' stem (default quality)")
    ap.add_argument("--merge", metavar="JSON", help="add the methods of an earlier run's quality.json (the same seed "
                                                    "and cells) to the tables")
    ap.add_argument("--rename", action="append", default=[], metavar="OLD=NEW",
                    help="with --merge: the earlier run's method OLD is shown as NEW")
    return ap.parse_args(argv)


def fmt(x: float | None) -> str:
    return "–" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3f}"


def write_markdown(path: Path, rows: list[dict[str, Any]], args: argparse.Namespace, wall_s: float) -> None:
    methods = [m for m in rows[0]["methods"]] if rows else []
    lines = [f"# Quality suite, seed {args.seed}", "",
             f"`.venv/bin/python benchmarks/quality.py {shlex.join(sys.argv[1:])}` — {len(rows)} cells, "
             f"{args.episodes} episodes a method, {args.iterations} iterations a decision, {wall_s:.0f} s. "
             "Ratio: the mean return over the exact optimum of the cell's own step limit (cells whose optimum is 0 "
             "are left out of the summary).", "",
             "| method | cells | min | 10th pct | median | cells ≥ 0.95 | cells below 0.95 by > 2 s.e. |",
             "|---|---|---|---|---|---|---|"]
    for m in methods:
        s = summary(rows, m)
        low = sum(1 for r in rows if m in r["methods"] and r["optimum"] > 1e-12
                  and r["methods"][m]["mean"] + 2 * r["methods"][m]["stderr"] < 0.95 * r["optimum"])
        lines.append(f"| {m} | {s['cells']} | {fmt(s.get('min'))} | {fmt(s.get('p10'))} | {fmt(s.get('median'))} | "
                     f"{s.get('at_least_95', 0)} | {low} |")
    checks = [m for m in methods if m.startswith("default ")]
    if checks:
        lines += ["", "More budget (the default at a larger budget against its 100-iteration result, within 2 s.e.): "
                  + "; ".join(f"{m}: {sum(bool(budget_holds(r, m)) for r in rows)} of "
                              f"{sum(budget_holds(r, m) is not None for r in rows)} cells hold" for m in checks)]
    swept = "auto" if any("auto" in r["methods"] for r in rows) else "default"
    ties = [r for r in rows if r["methods"].get(swept, {}).get("tie")]
    lines += ["", f"The α sweep of `{swept}` reported a tie on {len(ties)} of {len(rows)} cells.", "",
              "| cell | optimum | " + " | ".join(methods) + f" | α ({swept}) |",
              "|---|---|" + "---|" * len(methods) + "---|"]
    for r in rows:
        cells = " | ".join(f"{fmt(ratio(r, m))} ± {fmt(r['methods'][m]['stderr'] / r['optimum'])}"
                           if r["optimum"] > 1e-12 else fmt(r["methods"][m]["mean"]) for m in methods)
        alpha = r["methods"].get(swept, {}).get("alpha")
        lines.append(f"| {r['name']} | {r['optimum']:.3f} | {cells} | {alpha} |")
    path.write_text("\n".join(lines) + "\n")


def write_figure(path: Path, rows: list[dict[str, Any]]) -> None:
    """The default's ratio by map (rows, by size) and p (columns), step limits averaged; one panel per env."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    envs = sorted({r["cell"]["env"] for r in rows})
    fig, axes = plt.subplots(1, len(envs), figsize=(6 * len(envs), 4.5), squeeze=False)
    for ax, env in zip(axes[0], envs, strict=True):
        sub = [r for r in rows if r["cell"]["env"] == env and r["optimum"] > 1e-12 and "default" in r["methods"]]
        labels = sorted({(r["cell"]["cells"], r["cell"]["label"]) for r in sub})
        ps = sorted({r["cell"]["p"] for r in sub})
        grid = np.full((len(labels), len(ps)), np.nan)
        for i, (_, lab) in enumerate(labels):
            for j, p in enumerate(ps):
                vals = [ratio(r, "default") for r in sub if r["cell"]["label"] == lab and r["cell"]["p"] == p]
                if vals:
                    grid[i, j] = float(np.mean(vals))
        im = ax.imshow(grid, vmin=0.8, vmax=1.05, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(ps)), [f"{p:.2g}" for p in ps])
        ax.set_yticks(range(len(labels)), [lab for _, lab in labels])
        for i in range(grid.shape[0]):
            for j in range(grid.shape[1]):
                if not np.isnan(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7)
        ax.set_xlabel("p")
        ax.set_title(f"{env}: default / optimum")
        fig.colorbar(im, ax=ax)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def merge(rows: list[dict[str, Any]], path: str, rename: dict[str, str]) -> None:
    """Add to each row the methods its cell has in the earlier run at ``path`` (renamed), not run again here."""
    earlier = json.loads(Path(path).read_text())
    by_name = {r["name"]: r for r in earlier["rows"]}
    for row in rows:
        old = by_name.get(row["name"])
        same = old is not None and all(old["task"].split(k)[i] == row["task"].split(k)[i]
                                       for k, i in (("methods=", 0), ("iterations=", 1)))
        if not same:
            raise SystemExit(f"--merge: {path} has no run of {row['name']!r} with these settings")
        for m, v in old["methods"].items():
            row["methods"].setdefault(rename.get(m, m), v)


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    cells = suite(args.seed, args.random_maps, args.large)
    if args.only:
        cells = [c for c in cells if c.name.startswith(tuple(args.only.split("|")))]
    methods = tuple(m.strip() for m in args.methods.split(",") if m.strip())
    budgets = tuple(b.strip() for b in args.budgets.split(",") if b.strip())
    tasks = [QualityTask(c, methods, args.iterations, args.episodes, args.seed, budgets) for c in cells]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    partial = out / f"{args.name}.partial.jsonl"  # one line a finished cell: a cut run resumes from it
    done: dict[int, dict] = {}
    if partial.exists():
        for line in partial.read_text().splitlines():
            row = json.loads(line)
            if row.get("task") in [repr(t) for t in tasks]:
                done[[repr(t) for t in tasks].index(row["task"])] = row
    t0 = time.perf_counter()
    todo = [t for i, t in enumerate(tasks) if i not in done]
    be = make_backend(args.backend, max(1, min(args.workers, len(todo) or 1)), args.address)
    try:
        with partial.open("a") as f:
            for task, row in be.map_unordered(run_task, todo):
                row["task"] = repr(task)
                done[tasks.index(task)] = row
                f.write(json.dumps(row) + "\n")
                f.flush()
                shown = " ".join(f"{m} {fmt(ratio(row, m))}" for m in row["methods"])
                print(f"[{len(done)}/{len(tasks)}] {row['name']}: optimum {row['optimum']:.3f}; {shown}", flush=True)
    finally:
        be.close()
    rows = [done[i] for i in sorted(done)]
    wall = time.perf_counter() - t0
    if args.merge:
        merge(rows, args.merge, dict(r.split("=", 1) for r in args.rename))
    for m in rows[0]["methods"] if rows else ():
        s = summary(rows, m)
        print(f"{m:>14}: {s['cells']} cells, ratio min {fmt(s.get('min'))}, 10th pct {fmt(s.get('p10'))}, "
              f"median {fmt(s.get('median'))}")
    (out / f"{args.name}.json").write_text(json.dumps({"seed": args.seed, "args": vars(args), "wall_s": wall,
                                                       "rows": rows}, indent=1) + "\n")
    write_markdown(out / f"{args.name}.md", rows, args, wall)
    write_figure(out / "figures" / f"{args.name}.png", rows)
    partial.unlink()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
