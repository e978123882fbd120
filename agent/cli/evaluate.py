"""``pamcts evaluate``: play episodes with MCTS / PA-MCTS and report the mean return."""

from __future__ import annotations

import argparse
from typing import Any

from agent.cli.common import budget_args, env_args, eval_spec, print_result, report_sweep, sweep_args


def add_parser(sub: Any) -> None:
    """The ``evaluate`` command."""
    ev = sub.add_parser("evaluate", help="play episodes with MCTS / PA-MCTS and report the mean return")
    env_args(ev)
    budget_args(ev)
    ev.add_argument("--episodes", type=int, default=10)
    ev.add_argument("--workers", type=int, help="spawned worker processes / Ray CPUs (default: all cores)")
    ev.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="local process pool (default) or Ray tasks (pip install -e '.[ray]'); the same numbers")
    ev.add_argument("--address", help="Ray cluster address (default: start a local one)")
    ev.add_argument("--max-steps", type=int, help="the run's step limit (default: the env's): the world cuts the "
                                                  "episode there, and the search, the α sweep and the printed optimum "
                                                  "plan for it")
    sweep_args(ev)


def run(args: argparse.Namespace) -> int:
    """Evaluate; the α-selection line on stderr, the result on stdout."""
    from agent.experiments.evaluate import evaluate

    result = evaluate(eval_spec(args), workers=args.workers, backend=args.backend, address=args.address)
    report_sweep(result)
    print_result(result, args.json, skip=("returns", "alpha_selection"))
    return 0
