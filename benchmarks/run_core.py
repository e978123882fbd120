"""Core targets of the search: speed, deadline, memory and a decision-quality check.

Run: ``.venv/bin/python benchmarks/run_core.py [--quick]``. Prints one JSON line per measurement and
a summary table; numbers are what docs/benchmarks.md reports.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

RUNS = [
    ("cartpole g=50, 1000 iterations", ["bench", "--env", "cartpole", "--set", "gravity=50", "--iterations", "1000",
                                         "--decisions", "300"]),
    ("frozenlake p=1/3, 1000 iterations", ["bench", "--env", "frozenlake", "--set", "p=1/3", "--iterations", "1000",
                                            "--decisions", "300"]),
    ("cliffwalking p=0.2, 1000 iterations", ["bench", "--env", "cliffwalking", "--set", "p=0.2", "--iterations",
                                              "1000", "--decisions", "300"]),
    ("cartpole g=50, 20 ms", ["bench", "--env", "cartpole", "--set", "gravity=50", "--budget-ms", "20",
                              "--decisions", "500"]),
    ("frozenlake p=1/3, 20 ms", ["bench", "--env", "frozenlake", "--set", "p=1/3", "--budget-ms", "20",
                                 "--decisions", "500"]),
    ("cartpole g=50, 100k-iteration tree", ["bench", "--env", "cartpole", "--set", "gravity=50", "--iterations",
                                            "100000", "--decisions", "5"]),
    ("frozenlake p=1/3 MCTS 10 ms, 200 episodes", ["evaluate", "--env", "frozenlake", "--set", "p=1/3", "--method",
                                                   "mcts", "--budget-ms", "10", "--episodes", "200"]),
]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer decisions / episodes")
    args = ap.parse_args()
    rows = []
    for name, cmd in RUNS:
        if args.quick:
            cmd = [("20" if c in ("300", "500", "200") else c) for c in cmd]
        p = subprocess.run([sys.executable, "-m", "agent.cli", *cmd, "--json"], capture_output=True, text=True)
        if p.returncode != 0:
            print(p.stderr, file=sys.stderr)
            raise SystemExit(p.returncode)
        r = json.loads(p.stdout.strip().splitlines()[-1])
        r["name"] = name
        print(json.dumps(r), flush=True)
        rows.append(r)
    print()
    print(f"| {'run':<44} | iter/s | p50 ms | p99 ms | max ms | RSS MB | tree MB | mean return |")
    print(f"|{'-' * 46}|--------|--------|--------|--------|--------|---------|-------------|")
    for r in rows:
        p99 = r.get("decision_ms_p99", r.get("p99_decision_ms"))
        mx = r.get("decision_ms_max", r.get("max_decision_ms"))
        cells = [_fmt(r.get("iterations_per_s"), "{:,.0f}"), _fmt(r.get("decision_ms_p50")), _fmt(p99), _fmt(mx),
                 _fmt(r.get("peak_rss_mb"), "{:.0f}"), _fmt(r.get("tree_mb"), "{:.1f}"),
                 _fmt(r.get("mean_return"), "{:.3f}")]
        print(f"| {r['name']:<44} | " + " | ".join(cells) + " |")


def _fmt(v: object, fmt: str = "{:.2f}") -> str:
    return fmt.format(v) if isinstance(v, int | float) else "-"

if __name__ == "__main__":
    main()
