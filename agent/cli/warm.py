"""``pamcts warm``: compile what an agent runs, for every environment, into numba's disk cache (an install's
or an image's build step), so that a node's first start loads compiled code instead of compiling it."""

from __future__ import annotations

import argparse
import json
import time
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``warm`` command."""
    p = sub.add_parser("warm", help="compile what an agent runs into numba's disk cache (for an install or an image)")
    p.add_argument("--env", action="append", default=None, metavar="NAME",
                   help="an environment (repeat; default every registered one the daemon can plan)")


def run(args: argparse.Namespace) -> int:
    """Warm the environments named (an optional package one needs missing: exit 2), or every one whose packages are
    installed (the others are said and skipped)."""
    from agent.envs import get, names
    from agent.errors import MissingDependency
    from agent.nodes.daemon import warm

    envs = args.env or [n for n in names() if get(n).plannable_from_wire]
    for env in envs:
        get(env)  # ParamError naming an unknown one, before anything compiles
    took = {}
    for env in envs:
        start = time.perf_counter()
        try:
            warm(env)
        except MissingDependency as e:
            if args.env:
                raise
            print(json.dumps({"env": env, "skipped": str(e)}), flush=True)
            continue
        took[env] = round(time.perf_counter() - start, 2)
        print(json.dumps({"env": env, "s": took[env]}), flush=True)
    print(json.dumps({"warmed": took}), flush=True)
    return 0
