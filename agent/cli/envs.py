"""``pamcts envs``: the registered environments, and ``--check`` of their specs."""

from __future__ import annotations

import argparse
import json
from typing import Any


def add_parser(sub: Any) -> None:
    """The ``envs`` command."""
    en = sub.add_parser("envs", help="the registered environments: --set keys, tabular or not, plannable by the daemon")
    en.add_argument("--json", action="store_true", help="one JSON object per environment")
    en.add_argument("--check", nargs="*", metavar="ENV",
                    help="check these specs (none named: every one) with agent.envs.check_spec: params that "
                         "round-trip, a pure step, tables that sum to 1, a wire codec that decodes what it "
                         "encodes; exit code 1 if one fails")


def run(args: argparse.Namespace) -> int:
    """The list, or the checks (exit code 1 if one fails)."""
    if args.check is not None:
        return check_envs(args.check, args.json)
    list_envs(args.json)
    return 0


def list_envs(as_json: bool) -> None:
    """Print every registered environment (what ``--env`` accepts) and what it offers."""
    from agent.envs import specs

    for spec in specs():
        row = {"env": spec.name, "summary": spec.summary, "set": list(spec.set_keys), "tabular": spec.tabular,
               "world": spec.world is not None, "daemon": spec.plannable_from_wire,
               "estimator": spec.estimation.estimator is not None, "stale_q_checkpoint": spec.stale_q.checkpoint}
        if as_json:
            print(json.dumps(row))
        else:
            kind = "tabular" if row["tabular"] else "model"
            daemon = "daemon" if row["daemon"] else "no daemon"
            print(f"{spec.name:<14} {kind:<8} {daemon:<10} --set {','.join(spec.set_keys):<40} {spec.summary}")


def check_envs(names: list[str], as_json: bool) -> int:
    """``envs --check``: each named spec (none: every one) through ``check_spec``; 1 if one fails."""
    from agent.envs import check_spec, get, specs
    from agent.envs.check import SpecCheckError

    failed = 0
    for spec in [get(n) for n in names] or specs():
        try:
            check_spec(spec)
            problems = []
        except SpecCheckError as e:
            problems = e.problems
        failed += bool(problems)
        if as_json:
            print(json.dumps({"env": spec.name, "ok": not problems, "problems": problems}))
        else:
            print(f"{spec.name}: ok" if not problems else f"{spec.name}: {len(problems)} problem(s)")
            for p in problems:
                print(f"  - {p}")
    return 1 if failed else 0
