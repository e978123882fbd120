"""``pamcts demo``: the three nodes on an embedded Zenoh topology, with a change mid-run."""

from __future__ import annotations

import argparse
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``demo`` command."""
    de = sub.add_parser("demo", help="the three nodes on an embedded Zenoh topology, with a change mid-run")
    de.add_argument("--env", default="cartpole", help="an environment the daemon plans from the wire "
                    "(default cartpole; its spec's example change is injected)")
    de.add_argument("--duration", type=float, default=30.0, help="seconds; the change comes at one third (then up to "
                    "120 s more, until the α of the change is published)")
    de.add_argument("--run", default="demo")
    de.add_argument("--listen", action="append", metavar="EP", help="extra endpoint so outside peers can join")
    de.add_argument("--topology", choices=("peer", "router"), default="peer")
    de.add_argument("--json-summary", action="store_true", help="print the summary as one JSON line")
    de.add_argument("--period-ms", type=float, default=50.0)
    de.add_argument("--drift", action="append", metavar="KEY=RATE[@N]",
                    help="a drifting world instead of one change (as pamcts simulator --drift; repeatable)")
    de.add_argument("--nsgym", metavar="SCENARIO", help="NS-Gym's own env as the world (as pamcts simulator "
                    "--nsgym; the nsgym extra): lake, lake-slow, lake-fast, cart, cart-fast or cliff; sets --env")
    de.add_argument("--single-process", action="store_true",
                    help="instead: one process, CartPole whose gravity changes mid-episode (no Zenoh)")
    de.add_argument("--steps", type=int, default=300)
    de.add_argument("--change-at", type=int, default=100)
    de.add_argument("--gravity", type=float, default=50.0)
    de.add_argument("--budget-ms", type=float, default=20.0)
    de.add_argument("--rt-priority", type=int, metavar="N",
                    help="the simulator and the agent under SCHED_FIFO at N (needs root or CAP_SYS_NICE; default: the "
                         "normal policy, which measured better beside other busy processes on 2 cores)")
    de.add_argument("--seed", type=int, default=0)
    de.add_argument("--record", metavar="FILE.mcap", help="record the demo's run to this MCAP file (pamcts report)")
    de.add_argument("--dashboard", action="store_true", help="serve the live page (pamcts dashboard) too; "
                    "prints its URL")
    de.add_argument("--dashboard-port", type=int, default=8080, metavar="P", help="its port (default 8080; 0: free)")
    de.add_argument("--config", metavar="TOML", help="run config file (or PAMCTS_CONFIG): run, env, period_ms, "
                    "budget_ms, seed and [demo] duration, topology; flags override it")


def run(args: argparse.Namespace) -> int:
    """The embedded demo (or, with ``--single-process``, CartPole's gravity changing in one process)."""
    if args.single_process:
        from agent.experiments.demo import demo

        demo(steps=args.steps, change_at=args.change_at, gravity=args.gravity, budget_ms=args.budget_ms,
             seed=args.seed)
        return 0
    from agent.cli.record import demo_record_kwargs
    from agent.nodes.demo import demo as zdemo

    zdemo(env=args.env, duration_s=args.duration, run=args.run, listen=args.listen, topology=args.topology,
          period_ms=args.period_ms, budget_ms=args.budget_ms, json_summary=args.json_summary,
          dashboard=args.dashboard, dashboard_port=args.dashboard_port, drift=args.drift,
          rt_priority=args.rt_priority, nsgym=args.nsgym, **demo_record_kwargs(args.record))
    return 0
