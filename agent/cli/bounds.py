"""``pamcts bounds``: the paper's bounds (Theorem 1, Corollary 2.3) against exact values."""

from __future__ import annotations

import argparse
import json
from typing import Any

from agent.cli.common import set_keys_help
from agent.envs import names as env_names
from agent.models.base import Overrides


def add_parser(sub: Any) -> None:
    """The ``bounds`` command."""
    bo = sub.add_parser("bounds", help="the paper's bounds (Theorem 1, Corollary 2.3) against exact values")
    bo.add_argument("--env", required=True, choices=env_names(), help="a tabular environment")
    bo.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_keys_help())
    bo.add_argument("--delta", type=float, default=0.01, help="bound on the MCTS estimate error δ")
    bo.add_argument("--json", action="store_true")


def run(args: argparse.Namespace) -> int:
    """The bounds, as JSON or as a table."""
    from agent.experiments.bounds import bounds, format_bounds

    res = bounds(args.env, Overrides.parse(args.set).as_dict(), delta=args.delta)
    print(json.dumps(res) if args.json else format_bounds(res))
    return 0
