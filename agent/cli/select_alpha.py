"""``pamcts select-alpha``: pick α by a quick low-iteration PA-MCTS sweep on the changed model."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

from agent.cli.common import eval_spec, preset_args, set_keys_help, sweep_args
from agent.envs import names as env_names


def add_parser(sub: Any) -> None:
    """The ``select-alpha`` command."""
    sa = sub.add_parser("select-alpha", help="pick α by a quick low-iteration PA-MCTS sweep on the changed model")
    sa.add_argument("--env", required=True, choices=env_names())
    sa.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help=set_keys_help("the changed parameters"))
    sweep_args(sa, iterations_flag=True)
    sa.add_argument("--backup", choices=("mean", "bellman"),
                    help="the swept search: averaged rollout returns (the paper's) or Bellman backups (tabular; their "
                         "default)")
    sa.add_argument("--gamma", type=float, help="the search's discount (default: 1 - 1e-5 with Bellman backups, "
                                                "else 0.99)")
    preset_args(sa)
    sa.add_argument("--rollout", choices=("uniform", "paper", "stale-q"), default="uniform",
                    help="the swept search's rollout policy (see evaluate --rollout)")
    sa.add_argument("--c", type=float, help="the swept search's UCB1 constant (default: per environment)")
    sa.add_argument("--max-depth", type=int, metavar="D", help="the swept search's depth cap (default: the env's)")
    sa.add_argument("--q", dest="q_source", default="dqn", choices=("dqn", "stale-vi"),
                    help="the stale Q: the DDQN checkpoint, or value iteration on the stationary model (tabular)")
    sa.add_argument("--checkpoint", help="stale DDQN checkpoint (default: the shipped one, if it fits the problem)")
    sa.add_argument("--max-steps", type=int, help="the run's step limit (default: the env's); the sweep plans for it")
    sa.add_argument("--seed", type=int, default=0)
    sa.add_argument("--json", action="store_true")


def sweep(args: argparse.Namespace) -> dict:
    """``select-alpha``: the α sweep of the setting, searched as ``evaluate`` would search it."""
    from agent.envs import make_params
    from agent.experiments.evaluate import sweep_alpha

    spec = replace(eval_spec(args), iterations=1)  # the sweep searches with its own iterations (spec.sweep)
    spec.validate()
    res = sweep_alpha(spec)
    return {"env": spec.env, "params": make_params(spec.env, spec.sets).to_dict(), **res.to_dict()}


def print_sweep(res: dict) -> None:
    """``select-alpha``'s table: the chosen α, how it was scored, and every α's return."""
    tables, exact = res["score"] == "tables", res["score"] == "exact"
    how = (f"scored on the tables: {res['cells']} cells, {res['searches']} searches in "
           f"{res['rounds']} round{'s' if res['rounds'] > 1 else ''}" if tables
           else f"scored exactly on the tables: {res['cells']} cells, the policy known at every step" if exact
           else f"{res['rounds']} rounds")
    tie = "; a tie: every α within 1 s.e. of the best" if res["tie"] else ""
    print(f"chosen α = {res['alpha']}   ({res['wall_s']:.2f} s, {how}, "
          f"{res['iterations']} iterations per decision{tie})")
    kind, unit = ("expected", "searches a cell at most") if tables else ("mean", "episodes")
    for a, sc in res["scores"].items():
        if exact:
            print(f"  α = {float(a):<5} expected return {sc:8.4f}")
        else:
            print(f"  α = {float(a):<5} {kind} return {sc:8.4f} ± {res['stderr'][a]:.4f}  "
                  f"({res['episodes'][a]} {unit})")


def run(args: argparse.Namespace) -> int:
    """The sweep, as JSON or as a table."""
    res = sweep(args)
    if args.json:
        print(json.dumps(res))
    else:
        print_sweep(res)
    return 0
