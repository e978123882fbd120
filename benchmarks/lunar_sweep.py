"""The agent daemon's α sweep on LunarLander: how long it takes and what it chooses.

Runs the sweep exactly as the daemon's sweep worker does (``agent.nodes.daemon._sweep`` with the
daemon's ``SweepOptions`` under the spec's ``best`` preset) for each wind setting and seed, in
this process at normal priority, and reports wall-clock and CPU seconds (CPU seconds are what the sweep
costs on an idle core; the worker runs under ``SCHED_IDLE``, so on a busy machine it waits for a free
core). ``--horizon`` / ``--episodes`` / ``--iterations`` override the spec's values, for comparison.

Run from the repository root::

    .venv/bin/python benchmarks/lunar_sweep.py                         # wind 10, 15, 20 x seeds 0, 1
    .venv/bin/python benchmarks/lunar_sweep.py --horizon 1000 --episodes 4 --seeds 1   # the reproduction's
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

from agent.envs import get
from agent.nodes.daemon import SweepOptions, _sweep
from agent.planner import choose_search


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wind", action="append", help="wind_power settings (default 10, 15, 20)")
    ap.add_argument("--seeds", type=int, default=2, help="sweep seeds 0..N-1 per setting (default 2)")
    ap.add_argument("--horizon", type=int)
    ap.add_argument("--episodes", type=int)
    ap.add_argument("--iterations", type=int)
    ap.add_argument("--out", default="results/daemon/lunar_sweep.json")
    args = ap.parse_args(argv)
    overrides = {k: v for k in ("horizon", "episodes", "iterations") if (v := getattr(args, k)) is not None}
    spec = get("lunarlander")
    options = replace(SweepOptions().for_preset(spec.preset("best"), choose_search(spec, "best")), **overrides)
    rows = []
    qs: dict = {}
    tiny = replace(options, grid=(0.0, 1.0), iterations=2, horizon=5)  # the worker's warm-up: the stale Q loaded
    _sweep(spec, spec.default_params().to_dict(), tiny, 0, None, qs, None)
    for wind in args.wind or ["10", "15", "20"]:
        for seed in range(args.seeds):
            wall, cpu = time.perf_counter(), time.process_time()
            params = spec.make_params({"wind_power": wind}).to_dict()
            res = _sweep(spec, params, options, seed, None, qs, None)
            row = {"wind_power": float(wind), "seed": seed, "alpha": res.alpha,
                   "wall_s": round(time.perf_counter() - wall, 2), "cpu_s": round(time.process_time() - cpu, 2),
                   "scores": {str(a): round(s, 1) for a, s in res.scores.items()},
                   "episodes": {str(a): n for a, n in res.episodes.items()}, "searches": res.searches,
                   "cancelled": res.cancelled}
            rows.append(row)
            print(json.dumps(row), flush=True)
    report = {"benchmark": "the daemon's LunarLander α sweep", "command": " ".join(["benchmarks/lunar_sweep.py",
                                                                                      *(argv or sys.argv[1:])]),
              "date": time.strftime("%Y-%m-%d"), "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
              "loadavg_1min_after": round(os.getloadavg()[0], 2), "options": asdict(options), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
