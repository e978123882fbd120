"""``pamcts bench``: time D consecutive decisions in one process."""

from __future__ import annotations

import argparse
from typing import Any

from agent.cli.common import budget_args, env_args, eval_spec, print_result, report_sweep, sweep_args
from agent.models import ParamError


def add_parser(sub: Any) -> None:
    """The ``bench`` command."""
    be = sub.add_parser("bench", help="time D consecutive decisions in one process")
    env_args(be)
    budget_args(be)
    be.add_argument("--decisions", type=int, default=200)
    sweep_args(be)


def run(args: argparse.Namespace) -> int:
    """Time the decisions (α swept first where the spec asks for it)."""
    from agent.experiments.bench import bench
    from agent.experiments.evaluate import with_swept_alpha

    if args.decisions < 1:
        raise ParamError("decisions", f"{args.decisions!r} is outside the accepted range [1, inf)")
    spec = eval_spec(args)
    spec.validate()
    spec, sweep = with_swept_alpha(spec)
    result = bench(spec, args.decisions)
    if sweep is not None:
        result["alpha_selection"] = sweep.to_dict()
        report_sweep(result)
    print_result(result, args.json, skip=("alpha_selection",))
    return 0
