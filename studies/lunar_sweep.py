"""The agent daemon's α sweep on LunarLander: how long it takes and what it chooses.

Runs the sweep exactly as the daemon's sweep worker does (``agent.online.run_sweep`` of the request the
daemon's online agent makes, its ``daemon_sweep`` config under the spec's ``best`` preset) for each wind
setting and seed, in
this process at normal priority, and reports wall-clock and CPU seconds (CPU seconds are what the sweep
costs on an idle core; the worker runs under ``SCHED_IDLE``, so on a busy machine it waits for a free
core). ``--horizon`` / ``--episodes`` / ``--iterations`` override the spec's values, for comparison.

Run from the repository root::

    .venv/bin/python studies/lunar_sweep.py                         # wind 10, 15, 20 x seeds 0, 1
    .venv/bin/python studies/lunar_sweep.py --horizon 1000 --episodes 4 --seeds 1   # the reproduction's
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

from agent.envs import get
from agent.nodes.daemon import daemon_sweep
from agent.online import SearchCache, StaleQCache, SweepRequest, run_sweep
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
    options = daemon_sweep(spec.preset("best"), overrides)
    choice = replace(choose_search(spec, "best"), reuse=False, iteration_cap=None)  # OnlineAgent.sweep_choice
    qs, searches = StaleQCache(spec), SearchCache(spec)
    rows = []
    warm = SweepRequest(0, spec.default_params().to_dict(), 0, None, choice, options).warm_up()
    run_sweep(spec, warm, qs(spec.default_params()), searches)  # the worker's warm-up: the stale Q loaded
    for wind in args.wind or ["10", "15", "20"]:
        for seed in range(args.seeds):
            wall, cpu = time.perf_counter(), time.process_time()
            params = spec.make_params({"wind_power": wind})
            request = SweepRequest(0, params.to_dict(), seed, None, choice, options)
            res = run_sweep(spec, request, qs(params), searches)
            row = {"wind_power": float(wind), "seed": seed, "alpha": res.alpha,
                   "wall_s": round(time.perf_counter() - wall, 2), "cpu_s": round(time.process_time() - cpu, 2),
                   "scores": {str(a): round(s, 1) for a, s in res.scores.items()},
                   "episodes": {str(a): n for a, n in res.episodes.items()}, "searches": res.searches,
                   "cancelled": res.cancelled}
            rows.append(row)
            print(json.dumps(row), flush=True)
    report = {"benchmark": "the daemon's LunarLander α sweep", "command": " ".join(["studies/lunar_sweep.py",
                                                                                      *(argv or sys.argv[1:])]),
              "date": time.strftime("%Y-%m-%d"), "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
              "loadavg_1min_after": round(os.getloadavg()[0], 2), "options": options.to_dict(), "rows": rows}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=1) + "\n")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
